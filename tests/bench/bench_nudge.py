"""Why HCSF's corrections are large: λ and Q along the candidate line on intervened ticks.

HCSF applies u(λ) = (1 − λ)·u_human + λ·u_fb(x) with the smallest λ on its grid such that
Q(x, u(λ)) ≥ γ·V(x) (docs/safety.md). On every tick it intervenes, this bench also evaluates
min-twin Q at every candidate of the grid (the dense search's ``all_q``: the same bits the
filter saw) and records:

- the λ chosen and whether the constraint held there (it cannot when V(x) < 0: then
  γ·V > V and even the fallback falls short);
- Q along the line, as the share of the way from Q(u_human) to the threshold γ·V reached at
  λ = 0.25, 0.5, 0.75, 0.9 (1 = the constraint holds there; a straight line reaches it at
  λ_lin = (γV − Q_h)/(V − Q_h));
- the threshold's gaps: γV − Q_h (how far the driver's input falls short) against
  V − γV = (1 − γ)·V (the fallback's room above the threshold);
- which channel does it: Q with only the steering, only the throttle or only the brake moved
  to the fallback's, and whether that alone meets the constraint.

Drives: skills 1 and 2, today's synthetic drivers and the people family, through HCSF at the
protocol's γ with the shipped monitor.

Usage: python tests/bench/bench_nudge.py [--minutes 2] [--cars 4] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd

from hcsf.protocol import load_protocol
from hcsf.safety.filters import F32, HCSFFilter
from hcsf.safety.loading import load_monitor, packaged_monitor
from hcsf.sim.core import CoreConfig, racing_line
from hcsf.sim.people import make_novice
from hcsf.sim.track_io import default_circuit
from hcsf.study.filter_eval import protocol_hcsf_at
from hcsf.study.simulated_drive import drive

#: λ values at which Q's progress toward the threshold is reported.
PROFILE_LAMBDAS = (0.25, 0.5, 0.75, 0.9)
CHANNELS = ("steer", "throttle", "brake")


class RecordingHCSF(HCSFFilter):
    """HCSF that, on each intervened tick, keeps λ, Q along the line and per-channel Q."""

    rows: list[dict[str, float]]

    def _decide(self, obs: np.ndarray, u_human: np.ndarray) -> dict[str, object]:
        out = super()._decide(obs, u_human)
        if out["intervened"]:
            self.rows.append(self._row(obs, u_human, out))
        return out

    def _row(self, obs: np.ndarray, u_human: np.ndarray, out: dict[str, object]) -> dict:
        """What one intervened tick says about the candidate line."""
        probe = self._probe(obs, u_human)
        q = self.all_q(probe, u_human).astype(np.float64)
        threshold = float(self.threshold(probe))
        lam = self.grid.lambdas
        row = {"lam": float(out["lam"]), "met": bool(out["constraint_met"]), "v": probe.v,
               "q_h": probe.q_human, "threshold": threshold}  # fmt: skip
        short = threshold - probe.q_human
        for x in PROFILE_LAMBDAS:
            row[f"reach_{x:g}"] = (float(np.interp(x, lam, q)) - probe.q_human) / short
        spread = probe.v - probe.q_human
        row["lam_linear"] = short / spread if spread > 0 else np.nan
        swaps = np.repeat(u_human[None, :], 3, axis=0)
        for c in range(3):
            swaps[c, c] = probe.u_fb[c]
        q_swap = self.monitor.np_critic.min_rows(probe.base, swaps.astype(F32))
        row["distance"] = float(np.linalg.norm(probe.u_fb - u_human))
        for c, name in enumerate(CHANNELS):
            row[f"alone_{name}"] = bool(q_swap[c] >= threshold)
            row[f"gap_{name}"] = abs(float(probe.u_fb[c] - u_human[c]))
        return row


def nudge_rows(family: str, skill: int, minutes: float, cars: int, seed: int) -> pd.DataFrame:
    """Intervened ticks of ``cars`` drivers of ``family`` and ``skill`` behind HCSF."""
    track = default_circuit()
    monitor = load_monitor(packaged_monitor(), track)
    hcsf_at = protocol_hcsf_at(load_protocol(), monitor)
    gamma = hcsf_at(0.7).params.gamma
    filters = []
    for _ in range(cars):
        f = RecordingHCSF(monitor, hcsf_at(gamma).params)
        f.rows = []
        filters.append(f)
    line = racing_line(track, CoreConfig().ego, CoreConfig().line_grip)
    driver = make_novice(family, line, skill, n_cars=cars, session=1, seed=seed * 101 + skill)
    record = drive(track, driver, filters, [f"d{k}" for k in range(cars)], minutes * 60.0,
                   seed=seed + skill)  # fmt: skip
    rows = pd.DataFrame([r for f in filters for r in f.rows])
    rows["ticks"] = len(record.steps)
    return rows.assign(family=family, skill=skill)


def summary(rows: pd.DataFrame) -> dict[str, float]:
    """The figures of one family × skill's intervened ticks."""
    lam = rows["lam"]
    out = {
        "intervened": len(rows) / rows["ticks"].iloc[0],
        "lam_median": float(lam.median()),
        "lam_ge_0.9": float((lam >= 0.9).mean()),
        "lam_eq_1": float((lam >= 1.0).mean()),
        "v_negative": float((rows["v"] < 0).mean()),
        "met": float(rows["met"].mean()),
        "lam_linear_median": float(rows["lam_linear"].median()),
        "short_median": float((rows["threshold"] - rows["q_h"]).median()),
        "room_median": float((rows["v"] - rows["threshold"]).median()),
        "distance_median": float(rows["distance"].median()),
    }
    safe = rows[rows["v"] > 0]
    out["lam_median_v_pos"] = float(safe["lam"].median())
    out["lam_eq_1_v_pos"] = float((safe["lam"] >= 1.0).mean())
    out["lam_linear_median_v_pos"] = float(safe["lam_linear"].median())
    for x in PROFILE_LAMBDAS:
        out[f"reach_{x:g}"] = float(rows[f"reach_{x:g}"].median())
        out[f"reach_{x:g}_v_pos"] = float(safe[f"reach_{x:g}"].median())
    for name in CHANNELS:
        out[f"alone_{name}"] = float(rows[f"alone_{name}"].mean())
        out[f"gap_{name}"] = float(rows[f"gap_{name}"].median())
    return out


def main() -> None:
    """Run both families at skills 1 and 2 and print one table row each."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=2.0)
    parser.add_argument("--cars", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skills", default="1,2")
    args = parser.parse_args()
    table = []
    for family in ("synthetic", "people"):
        for skill in [int(k) for k in args.skills.split(",")]:
            start = time.perf_counter()
            rows = nudge_rows(family, skill, args.minutes, args.cars, args.seed)
            table.append({"family": family, "skill": skill, "ticks_intervened": len(rows),
                          **summary(rows), "seconds": time.perf_counter() - start})  # fmt: skip
    frame = pd.DataFrame(table)
    with pd.option_context("display.width", 250, "display.max_columns", 40):
        print(frame.round(3).T.to_string())


if __name__ == "__main__":
    main()

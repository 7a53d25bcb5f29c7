"""How early a perfect critic could warn, for a margin shaping and γ, before any training.

Unassisted synthetic drivers drive the default circuit; along each of their own trajectories
that ends in a failure (raw margin g < 0 at tick T), the discounted safety Bellman fixed
point of that trajectory is evaluated backwards,

    V_T = T(g_T),   V_t = (1 − γ)·T(g_t) + γ·min(T(g_t), V_{t+1}),

with T the margin shaping (``hcsf.safety.shaping``). Its *warning time* is how long V has
been ≤ 0 without interruption when the failure happens. It is an upper bound on how early
a critic of that equation could warn on these drivers (the drivers' own continuation stands
in for the fallback, which can only do better), so it shows, before a training run, whether
a setting warns too late (a fraction of a second) or far too early (most of the lap).

    python -m hcsf.study.warning_horizon --gammas 0.992,0.999 --shapings raw,capped:0.5

A shaping is ``raw``, ``capped:CAP[:FAILURE]`` or ``normalised:SCALE[:FAILURE]`` (metres;
the failure value defaults to −CAP for capped and −1 for normalised).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from hcsf.safety.filters import make_filter
from hcsf.safety.shaping import MarginShaping
from hcsf.sim.core import CoreConfig, racing_line
from hcsf.sim.drivers import SyntheticDriver
from hcsf.sim.track import Track
from hcsf.study.simulated_drive import drive

#: Before-failure lead times the table counts (s), and "far": more than 4 s before.
FAR_S = 4.0


@dataclass(frozen=True)
class FailingRun:
    """The raw margins of one trajectory from its start (or reset) to its failure tick."""

    participant: str
    margins: np.ndarray


def parse_shaping(text: str) -> MarginShaping:
    """``raw``, ``capped:CAP[:FAILURE]``, ``normalised:SCALE[:FAILURE]`` → the shaping."""
    kind, *numbers = text.strip().split(":")
    try:
        values = [float(v) for v in numbers]
    except ValueError:
        raise ValueError(f"shaping {text!r}: numbers after the kind, e.g. capped:0.5") from None
    if kind == "raw" and not values:
        return MarginShaping("raw")
    if kind in ("capped", "normalised") and 1 <= len(values) <= 2:
        size = values[0]
        fail = values[1] if len(values) == 2 else (-size if kind == "capped" else -1.0)
        return MarginShaping(kind, cap_m=size, scale_m=size, failure_value=fail)
    raise ValueError(
        f"shaping {text!r}: use raw, capped:CAP[:FAILURE] or normalised:SCALE[:FAILURE]"
    )


def shaping_label(s: MarginShaping) -> str:
    """A short name of the shaping for the table."""
    if s.kind == "raw":
        return "raw"
    size = s.cap_m if s.kind == "capped" else s.scale_m
    return f"{s.kind} {size:g} m, failure {s.failure_value:g}"


def failing_runs(
    track: Track, *, skill: int = 1, cars: int = 8, minutes: float = 3.0, seed: int = 0
) -> list[FailingRun]:
    """Drive ``cars`` unassisted synthetic drivers of ``skill`` and cut out every trajectory
    that ends in a failure (its ticks since the car's previous reset)."""
    line = racing_line(track, CoreConfig().ego, CoreConfig().line_grip)
    codes = [f"unassisted-skill{skill}-d{k}" for k in range(cars)]
    driver = SyntheticDriver(line, skill, n_cars=cars, session=1, seed=seed * 101 + skill)
    filters = [make_filter("none", None) for _ in codes]
    record = drive(track, driver, filters, codes, minutes * 60.0, seed=seed + skill)
    hz = CoreConfig().control_hz
    runs: list[FailingRun] = []
    for code, steps in record.steps.groupby("participant", sort=False):
        ev = record.events[record.events["participant"] == code]
        margin = steps.sort_values("step")["margin"].to_numpy(np.float64)
        start = 0
        for kind, t in zip(ev["kind"], ev["t"], strict=True):
            if kind != "reset":
                continue
            last = round(t * hz) - 1  # the tick after which the car was reset
            if margin[last] < 0:
                runs.append(FailingRun(str(code), margin[start : last + 1]))
            start = last + 1
    return runs


def fixed_point(g: np.ndarray, gamma: float) -> np.ndarray:
    """V along one trajectory ending in failure: V_T = g_T, V_t = (1−γ)g_t + γ·min(g_t, V_{t+1})."""
    v = np.empty_like(g)
    v[-1] = g[-1]
    for t in range(g.size - 2, -1, -1):
        v[t] = (1.0 - gamma) * g[t] + gamma * min(g[t], v[t + 1])
    return v


def warning_s(v: np.ndarray, hz: float) -> float:
    """Seconds V has been ≤ 0 without a break at the failure tick (0: only at the failure)."""
    safe = np.flatnonzero(v > 0)
    first_unsafe = safe[-1] + 1 if safe.size else 0
    return (v.size - 1 - first_unsafe) / hz


def horizon_table(
    runs: Sequence[FailingRun],
    shapings: Sequence[MarginShaping],
    gammas: Sequence[float],
    hz: float = 30.0,
) -> pd.DataFrame:
    """One row per shaping × γ: the warning times over ``runs`` and the share of the ticks
    more than `FAR_S` before a failure that V already calls unsafe (early alarms)."""
    rows = []
    for shaping in shapings:
        shaped = [shaping.apply(r.margins) for r in runs]
        for gamma in gammas:
            values = [fixed_point(g, gamma) for g in shaped]
            warn = np.array([warning_s(v, hz) for v in values])
            far = np.concatenate([v[: max(v.size - round(FAR_S * hz), 0)] for v in values])
            rows.append(
                {
                    "shaping": shaping_label(shaping),
                    "gamma": gamma,
                    "failures": len(runs),
                    "warning_median_s": float(np.median(warn)) if warn.size else np.nan,
                    "warning_p10_s": float(np.percentile(warn, 10)) if warn.size else np.nan,
                    "share_ge_1s": float((warn >= 1.0).mean()) if warn.size else np.nan,
                    "share_ge_2s": float((warn >= 2.0).mean()) if warn.size else np.nan,
                    "unsafe_far_share": float((far <= 0).mean()) if far.size else np.nan,
                }
            )
    return pd.DataFrame(rows)


def main(argv: Sequence[str] | None = None) -> int:
    """Drive once, print the table for every shaping × γ asked for."""
    from hcsf.sim.track_io import default_circuit

    p = argparse.ArgumentParser(prog="python -m hcsf.study.warning_horizon", description=__doc__)
    p.add_argument("--gammas", default="0.992,0.995,0.999")
    p.add_argument("--shapings", default="raw,capped:0.25,capped:0.5,capped:1")
    p.add_argument("--skill", type=int, default=1)
    p.add_argument("--cars", type=int, default=8)
    p.add_argument("--minutes", type=float, default=3.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    a = p.parse_args(argv)
    try:
        gammas = [float(x) for x in a.gammas.split(",")]
        shapings = [parse_shaping(x) for x in a.shapings.split(",")]
        if not all(0 < g < 1 for g in gammas):
            raise ValueError("every γ must be in (0, 1)")
    except ValueError as exc:
        p.error(str(exc))
    runs = failing_runs(
        default_circuit(), skill=a.skill, cars=a.cars, minutes=a.minutes, seed=a.seed
    )
    table = horizon_table(runs, shapings, gammas)
    if a.markdown:
        print(table.to_markdown(index=False, floatfmt=".3g"))
    else:
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

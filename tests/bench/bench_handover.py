"""When the filters hand over: how far a filter on a monitor can cut failures, and what HCSF did
before the failures it did not prevent.

Two measurements on one monitor (default: the shipped one), on the default circuit:

- ``bound``: the paired drives of ``hcsf evaluate-filters`` (skills 1-3) with five
  conditions: no filter, HCSF at γ = 0.7 and 0.9, LRSF at threshold 0, and the fallback
  policy alone (LRSF with a threshold no V reaches: the driver's input is never applied).
  The fallback alone bounds what a filter built on it can do.
- ``handover``: synthetic drivers of skills 1-3 behind HCSF (γ = 0.7); for every tick of the
  5 s before each failure (since the car's last reset), whether V ≤ 0, whether HCSF acted
  (λ > 0), the mean λ, whether it applied the fallback (λ = 1), the margin and the speed,
  in the windows 0-0.5, 0.5-1, 1-2, 2-4 and 4-5 s before the failure (the failure's
  episode only, the windows of ``warnings.csv``).

Run: ``make bench BENCH=handover`` or
``PYTHONPATH=platform:analysis python tests/bench/bench_handover.py [--monitor FILE]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from hcsf.safety.filters import SafetyFilter, make_filter
from hcsf.safety.loading import load_monitor
from hcsf.safety.monitor import SafetyMonitor
from hcsf.sim.core import CoreConfig, racing_line
from hcsf.sim.drivers import SyntheticDriver
from hcsf.sim.track import Track
from hcsf.sim.track_io import default_circuit
from hcsf.study.filter_eval import simulate_filters
from hcsf.study.simulated_drive import drive
from hcsf.study.warning_windows import WINDOWS_S, lead_times
from hcsf_analysis.metrics import step_measures

SKILLS = (1, 2, 3)
WINDOWS = (*WINDOWS_S, (4.0, 5.0))  # warnings.csv's windows, and the 5 s looked back
FAILURES = ("out_of_track", "collision")
NEVER = 1e9  # an LRSF threshold no V reaches: the fallback drives every tick


def conditions(monitor: SafetyMonitor) -> dict[str, object]:
    """The five conditions of the bound, as filter factories."""
    return {
        "none": lambda: make_filter("none", monitor),
        "hcsf_0.7": lambda: make_filter("hcsf", monitor, {"gamma": 0.7}),
        "hcsf_0.9": lambda: make_filter("hcsf", monitor, {"gamma": 0.9}),
        "lrsf_0": lambda: make_filter("lrsf", monitor, {"threshold": 0.0}),
        "fallback_alone": lambda: make_filter("lrsf", monitor, {"threshold": NEVER}),
    }


def bound(track: Track, monitor: SafetyMonitor, minutes: float, drivers: int) -> pd.DataFrame:
    """Failures per minute of each condition, skills pooled, and the cut against no filter."""
    run = simulate_filters(
        track,
        conditions(monitor),  # type: ignore[arg-type]
        measures=step_measures,
        skills=SKILLS,
        minutes=minutes,
        drivers=drivers,
        seed=0,
    )
    pooled = run.table.groupby("condition", sort=False)["failures_per_min"].mean()
    return pd.DataFrame({"failures_per_min": pooled, "cut": 1.0 - pooled / pooled["none"]})


def failure_ticks(steps: pd.DataFrame, events: pd.DataFrame, window_s: float) -> pd.DataFrame:
    """The ticks of the ``window_s`` seconds before each failure, in its episode (the lead
    times of `hcsf.study.warning_windows.lead_times`), with ``before_s`` and ``failure`` (the
    failure's time, per car)."""
    parts = []
    for code, mine in steps.groupby("participant", sort=False):
        ev = events[events["participant"] == code]
        t = mine["t"].to_numpy(float)
        failures = ev.loc[ev["kind"].isin(FAILURES), "t"].to_numpy(float)
        resets = np.sort(ev.loc[ev["kind"] == "reset", "t"].to_numpy(float))
        lead, _ = lead_times(t, failures, resets, end_s=np.inf)
        near = lead <= window_s
        parts.append(mine[near].assign(before_s=lead[near], failure=(t + lead)[near].round(6)))
    return pd.concat(parts, ignore_index=True)


def handover(track: Track, monitor: SafetyMonitor, minutes: float, drivers: int) -> dict:
    """Per window before the failures HCSF did not prevent: what V and the filter did."""
    line = racing_line(track, CoreConfig().ego, CoreConfig().line_grip)
    ticks = []
    for skill in SKILLS:
        driver = SyntheticDriver(
            line, skill, n_cars=drivers, session=1, seed=7 + skill, personas=list(range(drivers))
        )
        filters: list[SafetyFilter] = [
            make_filter("hcsf", monitor, {"gamma": 0.7}) for _ in range(drivers)
        ]
        gaps = np.random.default_rng([7, skill]).uniform(*CoreConfig().opponent_start_gap, drivers)
        codes = [f"skill{skill}-d{k}" for k in range(drivers)]
        record = drive(
            track, driver, filters, codes, minutes * 60.0, seed=7 + skill, opponent_gap=gaps
        )
        ticks.append(failure_ticks(record.steps, record.events, WINDOWS[-1][1]))
    data = pd.concat(ticks, ignore_index=True)
    if data.empty:
        raise SystemExit("handover: no failure behind HCSF to look at; drive longer (--minutes)")
    data["failure"] = list(zip(data["participant"], data["failure"], strict=True))
    failures = data["failure"].nunique()
    edges = [WINDOWS[0][0], *(hi for _, hi in WINDOWS)]
    data["window"] = pd.cut(data["before_s"], edges)  # (lo, hi], as warnings.csv
    lam = data["lam"].astype(float)
    data = data.assign(
        v_le0=data["v"].astype(float) <= 0,
        acted=lam > 0,
        fallback=lam >= 1.0,
        steer_error=data["human_steer"].abs() >= 0.7,
    )
    g = data.groupby("window", observed=True)
    table = pd.DataFrame(
        {
            "v_le0": g["v_le0"].mean(),
            "acted": g["acted"].mean(),
            "lam_mean": g["lam"].mean(),
            "fallback": g["fallback"].mean(),
            "margin_median": g["margin"].median(),
            "speed_median": g["speed"].median(),
        }
    )
    last_s = data[data["before_s"] <= 1.0].groupby("failure")["steer_error"].any()
    return {
        "failures": failures,
        "driver_minutes": len(SKILLS) * drivers * minutes,
        "steer_error_in_last_second": float(last_s.mean()),
        "windows": table,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--monitor", type=Path, default=None, help="default: the shipped one")
    parser.add_argument("--minutes", type=float, default=5.0)
    parser.add_argument("--drivers", type=int, default=4, help="handover: cars per skill")
    parser.add_argument("--out", type=Path, default=Path("out/bench/handover.json"))
    args = parser.parse_args()
    monitor, track = load_monitor(args.monitor), default_circuit()
    t0 = time.perf_counter()
    b = bound(track, monitor, args.minutes, drivers=2)
    print("failures/min, skills 1-3 pooled (2 drivers per cell):")
    print(b.round(3).to_string())
    h = handover(track, monitor, args.minutes, args.drivers)
    print(f"\nHCSF (γ = 0.7): {h['failures']} failures in {h['driver_minutes']:g} driver-minutes;")
    print(
        f"a steering increment of 0.7 or more in the last second: {h['steer_error_in_last_second']:.0%}"
    )
    print(h["windows"].round(3).to_string())
    print(f"\n{time.perf_counter() - t0:.0f} s")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    summary = {
        "monitor": str(args.monitor or "shipped"),
        "bound": b.round(4).to_dict(orient="index"),
        "handover": {
            **{k: v for k, v in h.items() if k != "windows"},
            "windows": {
                str(k): v for k, v in h["windows"].round(4).to_dict(orient="index").items()
            },
        },
    }
    args.out.write_text(json.dumps(summary, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()

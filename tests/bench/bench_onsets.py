"""How unassisted novices' failures begin, today's drivers against the people family (issue 32).

For each family and skill, ``--cars`` drivers drive ``--minutes`` with no filter; every
failure is checked by `hcsf.study.failure_onsets`: preceded by ≥ 1 s of rising risk (over the
speed the corner allows, or the margin falling), and whether a steering increment ≥ 0.7 came
in its last second (issue 32's figure: 97% of today's drivers' failures). Also the drivers'
per-tick cost (``act`` on ``--cars`` cars), the family's against today's.

Usage: python tests/bench/bench_onsets.py [--minutes 4] [--cars 8] [--skills 1,2,3]
       [--driver-mix FILE]

A mix file that cannot be used stops it with one line naming the problem (exit 2).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from hcsf.safety.filters import make_filter
from hcsf.sim.controls import increment_from_absolute
from hcsf.sim.core import BatchedRaceCore, CoreConfig, racing_line
from hcsf.sim.people import NOVICE_FAMILIES, DriverMixError, load_driver_mix, make_novice
from hcsf.sim.track_io import default_circuit
from hcsf.study.failure_onsets import allowed_speed, failure_onsets, onset_summary
from hcsf.study.simulated_drive import drive


def act_cost_us(family: str, skill: int, cars: int, mixes: dict, ticks: int = 1500) -> float:
    """Microseconds per ``act`` call of a ``family`` driver on ``cars`` cars: the median over
    ``ticks`` ticks (robust to a shared machine's load spikes)."""
    track = default_circuit()
    core = BatchedRaceCore(track, cars, CoreConfig(max_episode_steps=None), seed=0)
    core.reset(seed=0)
    driver = make_novice(family, core.line, skill, mixes, n_cars=cars, session=1, seed=1)
    spent = []
    for _ in range(ticks):
        view = core.view()
        start = time.perf_counter()
        out = driver.act(view)
        spent.append(time.perf_counter() - start)
        core.step(increment_from_absolute(out, core.controls[:cars]))
    return float(np.median(spent)) * 1e6


def main() -> int:
    """Print one line per family × skill: failures per minute and how they began."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=4.0)
    parser.add_argument("--cars", type=int, default=8)
    parser.add_argument("--skills", default="1,2,3")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--driver-mix", default=None)
    parser.add_argument("--cost-only", action="store_true", help="only the per-tick cost")
    args = parser.parse_args()
    try:
        mixes = load_driver_mix(args.driver_mix)
    except DriverMixError as exc:
        print(f"driver mix: {exc}", file=sys.stderr)
        return 2
    if args.cost_only:
        for cars in (8, 64):
            for family in NOVICE_FAMILIES:
                cost = act_cost_us(family, 1, cars, mixes)
                print(f"act on {cars} cars, {family}: {cost:.0f} µs per tick", flush=True)
        return 0
    track = default_circuit()
    line = racing_line(track, CoreConfig().ego, CoreConfig().line_grip)
    limit = allowed_speed(track)
    print("family     skill  fail/min  rising≥1s  over-speed≥1s  margin-falling≥1s  "
          "steer≥0.7 last 1s  failures  act µs/tick")  # fmt: skip
    for family in NOVICE_FAMILIES:
        for skill in [int(k) for k in args.skills.split(",")]:
            driver = make_novice(family, line, skill, mixes, n_cars=args.cars, session=1,
                                 seed=args.seed * 101 + skill)  # fmt: skip
            filters = [make_filter("none", None) for _ in range(args.cars)]
            codes = [f"{family}-{skill}-d{k}" for k in range(args.cars)]
            record = drive(track, driver, filters, codes, args.minutes * 60.0,
                           seed=args.seed + skill)  # fmt: skip
            s = onset_summary(failure_onsets(record, track, limit))
            cost = act_cost_us(family, skill, args.cars, mixes)
            print(f"{family:<10} {skill:>5}  {s['failures'] / (args.cars * args.minutes):8.2f}  "
                  f"{s['rising']:9.0%}  {s['over_speed']:13.0%}  {s['margin_falling']:17.0%}  "
                  f"{s['steer_jump']:17.0%}  {s['failures']:8d}  {cost:10.0f}", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark of the embedded simulator: batched throughput, single-step latency, lap times.

Run: ``make bench BENCH=sim`` (or ``python tests/bench/bench_sim.py [--quick]``).
Prints markdown tables for docs/benchmarks.md. The baseline for throughput is
measured in the same run: the same core stepped one car at a time in a Python loop.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "platform"))

from hcsf.sim.core import BatchedRaceCore, CoreConfig  # noqa: E402
from hcsf.sim.drivers import ExpertDriver, SyntheticDriver  # noqa: E402
from hcsf.sim.env import RaceEnv  # noqa: E402
from hcsf.sim.track import Track  # noqa: E402
from hcsf.sim.track_io import default_circuit, load_track  # noqa: E402

SHARED = Path(os.environ.get("HCSF_SHARED_DIR", REPO.parent / "shared"))


def throughput(track: Track, n_envs: int, n_opponents: int, steps: int) -> float:
    """Ego car-steps per second of the batched core, observations and resets included."""
    core = BatchedRaceCore(track, n_envs, CoreConfig(n_opponents=n_opponents), seed=0)
    core.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps + 10, n_envs, 3))
    actions[:, :, 1] = np.abs(actions[:, :, 1])  # mostly on the throttle: realistic speeds
    for k in range(10):
        core.step(actions[k])
    start = time.perf_counter()
    for k in range(steps):
        _, _, term, trunc, _ = core.step(actions[10 + k])
        done = np.flatnonzero(term | trunc)
        if done.size:
            core.reset_envs(done)
    return n_envs * steps / (time.perf_counter() - start)


def looped_baseline(track: Track, n_cars: int, n_opponents: int, steps: int) -> float:
    """Car-steps per second when each car is its own core, stepped in a Python loop."""
    cores = [
        BatchedRaceCore(track, 1, CoreConfig(n_opponents=n_opponents), seed=i)
        for i in range(n_cars)
    ]
    for c in cores:
        c.reset()
    action = np.array([[0.0, 1.0, -1.0]])
    start = time.perf_counter()
    for _ in range(steps):
        for c in cores:
            c.step(action)
    return n_cars * steps / (time.perf_counter() - start)


def latency(track: Track, n_opponents: int, steps: int) -> tuple[float, float]:
    """Median and 95th-percentile wall time (us) of one RaceEnv.step."""
    env = RaceEnv(track, seed=0, config=CoreConfig(n_opponents=n_opponents))
    env.reset()
    expert = ExpertDriver(env.core.line)
    times = []
    for _ in range(steps):
        action = expert.action(env.view(), env.core.controls[:1])[0]
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        times.append(time.perf_counter() - t0)
        if terminated or truncated:
            env.reset()
    us = np.asarray(times) * 1e6
    return float(np.median(us)), float(np.percentile(us, 95))


def expert_laps(track: Track) -> tuple[float, float, int]:
    """Standing-start and flying lap times (s) of the expert, and its failures."""
    core = BatchedRaceCore(track, 1, CoreConfig(n_opponents=0), seed=0)
    core.reset()
    expert = ExpertDriver(core.line)
    laps: list[float] = []
    failures = 0
    while len(laps) < 2 and core.time[0] < 600:
        _, _, term, trunc, info = core.step(expert.action(core.view(), core.controls[:1]))
        failures += int(info["failure"][0])
        if info["lap_completed"][0]:
            laps.append(float(info["last_lap_time"][0]))
        if term[0] or trunc[0]:
            core.reset_envs([0])
    laps += [float("nan")] * (2 - len(laps))
    return laps[0], laps[1], failures


def skill_run(track: Track, skill: int, drivers: int, minutes: float) -> dict[str, float]:
    """Synthetic drivers of one skill level racing one opponent each, without a filter."""
    core = BatchedRaceCore(track, drivers, CoreConfig(n_opponents=1), seed=skill)
    core.reset()
    driver = SyntheticDriver(core.line, skill=skill, n_cars=drivers, seed=100 + skill)
    fails = np.zeros(drivers)
    collisions = np.zeros(drivers)
    laps: list[float] = []
    clean: list[float] = []
    for _ in range(int(minutes * 60 * core.config.control_hz)):
        _, _, term, trunc, info = core.step(driver.action(core.view(), core.controls[:drivers]))
        fails += info["failure"]
        collisions += info["collision"]
        done_lap = info["lap_completed"]
        laps += list(info["last_lap_time"][done_lap])
        clean += list(info["last_lap_time"][done_lap & info["lap_clean"]])
        done = np.flatnonzero(term | trunc)
        if done.size:
            core.reset_envs(done)
            driver.reset(done)
    per_min = fails / minutes
    return {
        "fail_per_min": float(per_min.mean()),
        "fail_per_min_min": float(per_min.min()),
        "fail_per_min_max": float(per_min.max()),
        "collisions_per_min": float(collisions.mean() / minutes),
        "laps": len(laps),
        "mean_lap": float(np.mean(laps)) if laps else float("nan"),
        "mean_clean_lap": float(np.mean(clean)) if clean else float("nan"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer steps, one minute per skill")
    args = parser.parse_args()
    steps = 30 if args.quick else 150
    minutes = 1.0 if args.quick else 5.0
    ring = default_circuit()
    silverstone_file = SHARED / "tracks" / "tumftm_silverstone.csv"
    tracks = [("default circuit (hcsf-ring)", ring)]
    if silverstone_file.exists():
        tracks.append(("TUMFTM Silverstone", load_track(silverstone_file)))
    print("## Simulator (hcsf.sim)\n")
    print(f"- command: `python tests/bench/bench_sim.py{' --quick' if args.quick else ''}`")
    print(f"- machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    print(f"- date: {datetime.now(UTC):%Y-%m-%d %H:%M} UTC\n")

    print("### Batched throughput (default circuit, random actions, resets included)\n")
    print("Each figure: median (best) of 3 repetitions; the machine is shared, so compare")
    print("rows of one run, not runs of different days.\n")
    print("| cars | opponents per car | ego car-steps/s | vehicles simulated/s |")
    print("|---|---|---|---|")
    for n, m in ((1024, 1), (1024, 0), (256, 1)):
        rates = [throughput(ring, n, m, steps) for _ in range(3)]
        med, best = float(np.median(rates)), max(rates)
        print(
            f"| {n} | {m} | {med:,.0f} ({best:,.0f}) "
            f"| {med * (1 + m):,.0f} ({best * (1 + m):,.0f}) |"
        )
    rates = [looped_baseline(ring, 32, 1, max(steps // 3, 10)) for _ in range(3)]
    med, best = float(np.median(rates)), max(rates)
    print(
        f"| baseline: 32 single-car cores stepped in a Python loop | 1 | {med:,.0f} ({best:,.0f}) "
        f"| {2 * med:,.0f} ({2 * best:,.0f}) |"
    )
    print()

    print("### Single-car step latency (RaceEnv.step, expert driving)\n")
    print("| opponents | median (us) | 95th percentile (us) |")
    print("|---|---|---|")
    for m in (1, 0):
        med, p95 = latency(ring, m, 600 if args.quick else 3000)
        print(f"| {m} | {med:.0f} | {p95:.0f} |")
    print()

    if not silverstone_file.exists():
        print(f"(no Silverstone figures: {silverstone_file} not found; set HCSF_SHARED_DIR)\n")
    for name, track in tracks:
        first, flying, failures = expert_laps(track)
        print(f"### Lap times on the {name}, {track.length:.0f} m\n")
        print(
            f"- scripted expert (GT3): standing start {first:.2f} s, flying lap {flying:.2f} s, "
            f"failures {failures}\n"
        )
        print(
            f"Synthetic drivers without a filter, 8 per level, {minutes:g} min each, "
            "one opponent (strength 50%, aggression 30%); failures = margin < 0 "
            "(off track or collision), each followed by a reset at the closest reference point.\n"
        )
        print(
            "| skill | failures/min (mean, min-max over drivers) | collisions/min | laps | "
            "mean lap (s) | mean clean lap (s) |"
        )
        print("|---|---|---|---|---|---|")
        for skill in (1, 2, 3, 4, 5):
            r = skill_run(track, skill, 8, minutes)
            print(
                f"| {skill} | {r['fail_per_min']:.2f} ({r['fail_per_min_min']:.1f}-"
                f"{r['fail_per_min_max']:.1f}) | {r['collisions_per_min']:.2f} | {r['laps']} | "
                f"{r['mean_lap']:.1f} | {r['mean_clean_lap']:.1f} |"
            )
        print()


if __name__ == "__main__":
    main()

"""Benchmark: a CPU-bound batch of studies on a local 2-worker Ray cluster against a 1-worker one.

Run with `make bench BENCH=ray` (needs ray, root for `unshare -n`, and no other Ray of yours
on the machine's ports is touched). For each CPU count it starts a Ray head with that many
CPUs in a loopback-only network namespace (tests/cluster/local_cluster.py), runs a driver in
the namespace that times `map_tasks(TASK, seeds, ray_address=...)`, and stops the cluster by
killing the namespace's processes. The results of both runs must be equal (same seeds, same
results).

The task is a parameter: ``--task MODULE:FUNCTION``, a function of one int seed (importable
on the workers: the repository root is on their path), so `hcsf power`'s studies plug in
unchanged. The default, `analysis_study`, is one pure-analysis study: a null-label synthetic
study of the paper's size (tests/bench/bench_null_verdicts.py) through the report's whole
procedure (omnibus, SME, Tukey, equivalence, verdicts). Issue 31's goal: 2 workers ≥ 1.8×
faster than 1. Prints the figures (with the load average, which on a shared machine caps the
ratio) and writes out/bench/ray.json.

    nice python tests/bench/bench_ray.py [--task MODULE:FUNCTION] [--studies 24] [--cpus 1,2,1,2]

``--cpus`` lists the clusters in the order they run: alternating them (the default) spreads a
shared machine's changing load over both; the speed-up is against the mean of the runs with
the fewest CPUs.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_TASK = "tests.bench.bench_ray:analysis_study"


def analysis_study(seed: int) -> list[str]:
    """One null-label study's verdicts, claim by claim (what the batch's results are)."""
    import warnings

    from tests.bench.bench_null_verdicts import null_label_verdicts

    warnings.simplefilter("ignore")
    _, verdicts = null_label_verdicts(seed, steps=False)
    return [f"{v['claim']}={v['verdict']}" for v in verdicts]


def task_named(name: str):
    """``MODULE:FUNCTION`` → the function."""
    module, _, function = name.partition(":")
    return getattr(importlib.import_module(module), function)


def timed(item: tuple[str, int]) -> dict:
    """Run task ``item[0]`` on seed ``item[1]``: its result, wall interval and CPU seconds."""
    task, seed = item
    start, cpu = time.time(), time.process_time()
    result = task_named(task)(seed)
    return {"result": result, "start": start, "end": time.time(),
            "cpu_s": time.process_time() - cpu}  # fmt: skip


def drive(task: str, studies: int, address: str) -> None:
    """The driver (inside the cluster's namespace): time the batch, print it as JSON."""
    from hcsf.tasks import map_tasks

    start = time.perf_counter()
    done = map_tasks(timed, [(task, seed) for seed in range(studies)], ray_address=address)
    wall = time.perf_counter() - start
    busy = sum(d["end"] - d["start"] for d in done)
    print(json.dumps({"wall_s": wall, "results": [d["result"] for d in done],
                      "task_cpu_s": sum(d["cpu_s"] for d in done), "concurrency": busy / wall}))  # fmt: skip


def on_cluster(cpus: int, task: str, studies: int) -> dict:
    """Wall seconds and results of the batch on a fresh cluster of ``cpus`` CPUs."""
    from tests.cluster.local_cluster import start, stop

    cluster = start(cpus)
    try:
        load = os.getloadavg()[0]
        done = cluster.run(sys.executable, __file__, "--drive", "--task", task, "--studies",
                           str(studies), "--address", cluster.address, timeout=3600)  # fmt: skip
        if done.returncode != 0:
            raise RuntimeError(done.stderr[-3000:])
        out = json.loads(done.stdout.strip().splitlines()[-1])
        return {"cpus": cpus, "wall_s": out["wall_s"], "load_before": load,
                "task_cpu_s": out["task_cpu_s"], "concurrency": out["concurrency"],
                "load_after": os.getloadavg()[0], "results": out["results"]}  # fmt: skip
    finally:
        stop(cluster)


def spin(_: int) -> float:
    """A fixed pure-Python loop (the calibration's unit of work); its CPU seconds."""
    start, x = time.process_time(), 0
    for i in range(5_000_000):
        x += i
    return time.process_time() - start


def machine_parallelism() -> float:
    """How much faster 2 processes do 4 loops than 1 process, here and now (2.0: two free
    cores; near 1.0: the machine's other load leaves this user about one core's worth)."""
    from multiprocessing import get_context

    walls = []
    for n in (1, 2):
        start = time.perf_counter()
        with get_context("spawn").Pool(n) as pool:
            pool.map(spin, range(4))
        walls.append(time.perf_counter() - start)
    return walls[0] / walls[1]


def mean_wall(runs: list[dict], cpus: int) -> float:
    """The mean wall seconds of the runs on ``cpus`` CPUs."""
    walls = [r["wall_s"] for r in runs if r["cpus"] == cpus]
    return sum(walls) / len(walls)


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), else the machine type."""
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.machine()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default=DEFAULT_TASK, help="MODULE:FUNCTION of one int seed")
    parser.add_argument("--studies", type=int, default=24, help="seeds 0 … N-1")
    parser.add_argument("--cpus", default="1,2,1,2", help="the clusters' CPU counts, in order")
    parser.add_argument("--drive", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--address", help=argparse.SUPPRESS)
    args = parser.parse_args()
    sys.path[:0] = [str(ROOT), str(ROOT / "platform"), str(ROOT / "analysis")]
    if args.drive:
        drive(args.task, args.studies, args.address)
        return
    before = machine_parallelism()
    runs = [on_cluster(int(c), args.task, args.studies) for c in args.cpus.split(",")]
    after = machine_parallelism()
    same = all(r["results"] == runs[0]["results"] for r in runs)
    base = mean_wall(runs, min(r["cpus"] for r in runs))
    print(f"## Ray batch ({datetime.now(UTC):%Y-%m-%d %H:%M} UTC)")
    print(f"machine: {cpu_model()}, {os.cpu_count()} CPU; task {args.task}, {args.studies} "
          f"studies; results equal across runs: {same}")  # fmt: skip
    print("| run | cluster CPUs | wall s | per study s | speed-up | tasks' CPU s | tasks running "
          "at once (mean) | load avg before → after |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for i, r in enumerate(runs, start=1):
        print(f"| {i} | {r['cpus']} | {r['wall_s']:.1f} | {r['wall_s'] / args.studies:.2f} | "
              f"{base / r['wall_s']:.2f}× | {r['task_cpu_s']:.0f} | {r['concurrency']:.2f} | "
              f"{r['load_before']:.1f} → {r['load_after']:.1f} |")  # fmt: skip
    print(f"the machine's parallelism (2 processes against 1 on a pure loop): {before:.2f}× "
          f"before, {after:.2f}× after")  # fmt: skip
    for cpus in sorted({r["cpus"] for r in runs}):
        print(f"{cpus} CPU: mean wall {mean_wall(runs, cpus):.1f} s, speed-up "
              f"{base / mean_wall(runs, cpus):.2f}× over the fewest CPUs")  # fmt: skip
    out = ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    summary = {k: [{n: r[n] for n in r if n != "results"} for r in runs] for k in ("runs",)}
    (out / "ray.json").write_text(json.dumps({**summary, "task": args.task,
                                              "studies": args.studies, "same": same,
                                              "parallelism": [before, after]}, indent=1))  # fmt: skip
    if not same:
        raise SystemExit("the runs' results differ: the same seeds must give the same results")


if __name__ == "__main__":
    main()

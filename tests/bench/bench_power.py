"""Benchmark: `hcsf power` on 2 local cores, and the N each claim needs from a paper-sized pilot.

1. Pilot-based: a synthetic pilot of 8 participants per group (sessions 5/10/5 min, the
   paper's directions of effect), ``--studies`` per size at 30, 45, 60 and 83 participants,
   ``--workers 2``, run as `nice -n 10 hcsf power ...` (the machine is shared: the load
   average before and after is printed). The goal is 1,000 studies × 4 sizes ≤ 5 min; with
   fewer studies the time of 1,000 is extrapolated from the CPU seconds per study.
   Before and after in the same run: ``--reference`` studies of 83 (seeded as the run's)
   analysed in this process by the report's path on frames (`run_study_reference`, the
   per-study procedure `hcsf power` ran before issue 31's speed-up) and by the fast path
   on arrays (`run_study`, what `hcsf power` runs now): CPU seconds per study of each.
2. ``--paper``: a pilot of the paper's size (29, 29, 25 participants, 5/10/5 min) and the
   N at which each claim is supported with probability ≥ 80% (sizes 30 … 200).

    PYTHONPATH=platform:analysis python tests/bench/bench_power.py [--studies 1000] [--paper]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd

from hcsf_analysis.power.run import prepare
from hcsf_analysis.power.simulate import run_study, run_study_reference
from hcsf_analysis.synthetic import SyntheticConfig, synthetic_study, write_export

REPO = Path(__file__).resolve().parents[2]
GOAL_S = 300.0


def _pilot(folder: Path, per_group: dict[str, int]) -> Path:
    cfg = SyntheticConfig(sizes=per_group, seed=31)
    return write_export(synthetic_study(cfg), folder)


def _run(pilot: Path, out: Path, sizes: str, studies: int, workers: int, effects: list[str]):
    """One `nice -n 10 hcsf power` run: (wall s, children's CPU s, load before, after)."""
    cmd = ["nice", "-n", "10", sys.executable, "-m", "hcsf", "power", "--from", str(pilot),
           "--participants", sizes, "--studies", str(studies), "--seed", "2026",
           "--workers", str(workers), "--out", str(out), "--no-static"]  # fmt: skip
    for e in effects:
        cmd += ["--effect", e]
    before = os.getloadavg()
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - t
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(done.stderr)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    return wall, cpu, before, os.getloadavg(), done.stdout


def _per_study(pilot: Path, studies: int) -> dict[str, float]:
    """CPU s per study of N = 83 by the report's path and by the fast path, in-process."""
    tasks = prepare(pilot, "83", studies + 1, 2026, []).tasks
    run_study(tasks[0]), run_study_reference(tasks[0])  # caches and imports: not counted
    out = {}
    for name, fn in (("report_path", run_study_reference), ("fast_path", run_study)):
        t = time.process_time()
        outcomes = [fn(task) for task in tasks[1:]]
        out[f"{name}_cpu_s_per_study"] = round((time.process_time() - t) / studies, 4)
        out.setdefault("outcomes", outcomes)
        out["same_verdicts"] = out["outcomes"] == outcomes
    del out["outcomes"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--studies", type=int, default=1000)
    ap.add_argument("--sizes", default="30,45,60,83")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--reference", type=int, default=5, help="Studies timed on both paths.")
    ap.add_argument("--paper", action="store_true", help="Also the paper-sized pilot's N.")
    ap.add_argument("--paper-studies", type=int, default=200)
    ap.add_argument("--paper-sizes", default="30,45,60,83,120,160,200")
    args = ap.parse_args()
    print(f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores")  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="bench-power-") as tmp:
        root = Path(tmp)
        t = time.perf_counter()
        pilot = _pilot(root / "pilot", {"hcsf": 8, "lrsf": 8, "unassisted": 8})
        print(f"pilot (8 per group) written in {time.perf_counter() - t:.1f} s")
        if args.reference:
            print(json.dumps({"reference_studies": args.reference,
                              **_per_study(pilot, args.reference)}))  # fmt: skip
        n_sizes = len(args.sizes.split(","))
        wall, cpu, before, after, _ = _run(pilot, root / "out", args.sizes, args.studies,
                                           args.workers, [])  # fmt: skip
        total = args.studies * n_sizes
        per = cpu / total
        result = {
            "studies": total,
            "wall_s": round(wall, 1),
            "cpu_s": round(cpu, 1),
            "cpu_s_per_study": round(per, 3),
            "load_before": [round(x, 2) for x in before],
            "load_after": [round(x, 2) for x in after],
            "extrapolated_4000_on_2_idle_cores_s": round(per * 1000 * n_sizes / 2, 0),
            "goal_s": GOAL_S,
        }
        print(json.dumps(result))
        if args.paper:
            t = time.perf_counter()
            paper = _pilot(root / "paper", {"hcsf": 29, "lrsf": 29, "unassisted": 25})
            print(f"paper-sized pilot (29/29/25) written in {time.perf_counter() - t:.1f} s")
            wall, cpu, before, after, out = _run(paper, root / "paper-out", args.paper_sizes,
                                                 args.paper_studies, args.workers, [])  # fmt: skip
            print(out)
            table = pd.read_csv(root / "paper-out" / "power.csv")
            sup = table[table["verdict"] == "supported"]
            print(sup.pivot(index="claim", columns="participants", values="probability")
                  .round(2).to_string())  # fmt: skip
            print(json.dumps({"paper_wall_s": round(wall, 1), "paper_cpu_s": round(cpu, 1),
                              "load_before": before, "load_after": after}))  # fmt: skip


if __name__ == "__main__":
    main()

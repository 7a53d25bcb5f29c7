"""Benchmark: a small simulated study through `hcsf simulate-study`, projected to the paper's size.

Run with `make bench BENCH=simulate`. Runs `hcsf simulate-study` as a process on a fresh
SQLite file (BENCH_PARTICIPANTS, default 12, at BENCH_SCALE, default 0.1 of the protocol's
minutes, BENCH_WORKERS default one per core), and in the same run one participant alone with
one worker (the fixed cost: imports, the monitor, the track). The projection to 83
participants at full length scales the part above the fixed cost by the ticks driven and the
database by its size per tick. Issue 13's goals: one participant's 20-minute protocol ≤ 30 s,
an 83-participant study ≤ 45 min on 2 cores. Prints the figures and writes out/bench/simulate.json.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
N = int(os.environ.get("BENCH_PARTICIPANTS", "12"))
SCALE = float(os.environ.get("BENCH_SCALE", "0.1"))
WORKERS = int(os.environ.get("BENCH_WORKERS", str(os.cpu_count() or 1)))
PAPER_N = 83
PROTOCOL_MIN = 20.0  # 5 + 10 + 5


def simulate(folder: Path, n: int, workers: int) -> tuple[float, float, int]:
    """Wall and CPU seconds of one `simulate-study`, and its database's bytes."""
    db = folder / f"n{n}w{workers}.sqlite"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT / "platform"), str(ROOT / "analysis")]),
    }
    cmd = [sys.executable, "-m", "hcsf.cli", "--db", f"sqlite:///{db}", "simulate-study",
           "--participants", str(n), "--minutes-scale", str(SCALE), "--workers", str(workers),
           "--quiet"]  # fmt: skip
    before = os.times()
    start = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True)
    wall = time.perf_counter() - start
    after = os.times()
    cpu = (after.children_user - before.children_user) + (
        after.children_system - before.children_system
    )
    size = sum(p.stat().st_size for p in folder.glob(f"{db.name}*"))
    return wall, cpu, size


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="hcsf-bench-sim-") as tmp:
        folder = Path(tmp)
        one_wall, one_cpu, _ = simulate(folder, 1, 1)
        wall, cpu, size = simulate(folder, N, WORKERS)
    # CPU model: a run of n participants on w workers costs w * fixed + n * drive (fixed: a
    # worker's imports, monitor and track; drive: one participant's sessions at SCALE).
    w = min(WORKERS, N)
    drive = max(cpu - w * one_cpu, 0.0) / (N - w) if w < N else one_cpu
    fixed = max(one_cpu - drive, 0.0)
    full_drive = drive / SCALE  # ticks scale with the minutes (per-session costs too: conservative)
    projected_cpu = min(WORKERS, PAPER_N) * fixed + PAPER_N * full_drive
    projected_wall = projected_cpu / min(WORKERS, os.cpu_count() or 1)
    result = {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}",
        "participants": N,
        "minutes_scale": SCALE,
        "workers": WORKERS,
        "wall_s": round(wall, 1),
        "cpu_s": round(cpu, 1),
        "db_bytes": size,
        "one_participant_wall_s": round(one_wall, 1),
        "one_participant_cpu_s": round(one_cpu, 1),
        "fixed_cpu_s_per_worker": round(fixed, 1),
        "one_full_protocol_cpu_s": round(full_drive, 1),
        "projected_83_full_wall_min": round(projected_wall / 60, 1),
        "projected_83_full_db_gb": round(size / SCALE * PAPER_N / N / 1e9, 2),
    }
    out = ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    (out / "simulate.json").write_text(json.dumps(result, indent=2), encoding="utf-8")
    for key, value in result.items():
        print(f"{key:32} {value}")


if __name__ == "__main__":
    main()

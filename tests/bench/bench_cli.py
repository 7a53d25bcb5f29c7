"""Benchmark: how long `hcsf` takes to start, as whole processes, against what it cannot avoid.

Run with `make bench BENCH=cli`. Each round runs, one after the other: `python -c pass`,
`python -c "import typer, sqlalchemy.orm, pydantic_settings"` (the libraries every database
command needs), `hcsf --help`, `hcsf participant add` (a new participant each round) and
`hcsf assign` (that participant), on a fresh SQLite file. Rounds interleave the commands so
that a busy machine slows them alike; the figures are medians over the rounds. Goals
(issue 11): `--help` within 0.5 s of `python -c pass`; `participant add` and `assign` within
0.3 s of the import baseline. Prints a table and writes out/bench/cli.json.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

ROUNDS = 10
IMPORTS = "import typer, sqlalchemy.orm, pydantic_settings"
GOALS = {  # command: (baseline, most seconds over its median)
    "hcsf --help": ("python -c pass", 0.5),
    "hcsf participant add": (f'python -c "{IMPORTS}"', 0.3),
    "hcsf assign": (f'python -c "{IMPORTS}"', 0.3),
}


def hcsf_command() -> list[str]:
    """The `hcsf` console script beside this Python (what a lab runs), else `python -m hcsf.cli`."""
    script = Path(sys.executable).parent / "hcsf"
    return [str(script)] if script.exists() else [sys.executable, "-m", "hcsf.cli"]


def timed(argv: list[str], env: dict[str, str]) -> float:
    """Wall-clock seconds of one process from start to exit; a failure stops the benchmark."""
    start = time.perf_counter()
    done = subprocess.run(argv, env=env, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({done.returncode}): {done.stderr.strip()}")
    return elapsed


def main() -> None:
    hcsf = hcsf_command()
    folder = Path(tempfile.mkdtemp(prefix="hcsf-bench-cli-"))
    env = {
        **os.environ,
        "HCSF_DATABASE_URL": f"sqlite:///{folder / 'study.sqlite'}",
        "HCSF_OPERATOR": "bench",
    }
    subprocess.run([*hcsf, "db", "upgrade"], env=env, check=True, capture_output=True)
    load_before = os.getloadavg()
    times: dict[str, list[float]] = {name: [] for name in ("python -c pass", *GOALS)}
    times[f'python -c "{IMPORTS}"'] = []
    for k in range(1, ROUNDS + 1):
        code, skill = f"B{k:03d}", str(1 + k % 5)
        runs = {
            "python -c pass": [sys.executable, "-c", "pass"],
            f'python -c "{IMPORTS}"': [sys.executable, "-c", IMPORTS],
            "hcsf --help": [*hcsf, "--help"],
            "hcsf participant add": [*hcsf, "participant", "add", code, "--skill", skill],
            "hcsf assign": [*hcsf, "assign", code],
        }
        for name, argv in runs.items():
            times[name].append(timed(argv, env))
    load_after = os.getloadavg()
    shutil.rmtree(folder)

    medians = {name: statistics.median(t) for name, t in times.items()}
    print(f"{'process':<62}{'median s':>10}{'min s':>8}{'max s':>8}")
    for name, t in times.items():
        print(f"{name:<62}{medians[name]:>10.3f}{min(t):>8.3f}{max(t):>8.3f}")
    print()
    goals = {}
    for name, (baseline, budget) in GOALS.items():
        over = medians[name] - medians[baseline]
        met = over <= budget
        goals[name] = {"baseline": baseline, "over_s": over, "budget_s": budget, "met": met}
        print(
            f"{name:<22} {over:+.3f} s over {baseline} (goal <= {budget:.1f} s): "
            f"{'met' if met else 'NOT met'}"
        )
    results = {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "load_average_1min": {"before": load_before[0], "after": load_after[0]},
        "hcsf": " ".join(hcsf),
        "rounds": ROUNDS,
        "seconds": times,
        "median_s": medians,
        "goals": goals,
    }
    print(f"load average (1 min): {load_before[0]:.2f} before, {load_after[0]:.2f} after")
    out = Path("out/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "cli.json").write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()

"""Benchmark: how long `hcsf` takes to start, as whole processes, against what it cannot avoid.

Run with `make bench BENCH=cli`. Each round runs, one after the other: `python -c pass`,
`python -c "import typer, sqlalchemy.orm, pydantic_settings"` (the libraries every database
command needs), `hcsf --help`, `hcsf analyze --help`, `hcsf participant add` (a new
participant each round) and `hcsf assign` (that participant), on a fresh SQLite file. Rounds
interleave the commands so that a busy machine slows them alike; the figures are medians
over the rounds. Goals (issues 11 and 17): `--help` and `analyze --help` within 0.5 s of
`python -c pass`; `participant add` and `assign` within 0.3 s of the import baseline, as
wall-clock time; the processes' CPU time is printed beside it (on a machine shared with
other work it is the steadier figure). Prints a table and writes out/bench/cli.json.

With `BENCH_CLI_BEFORE=DIR` (a folder holding an older tree's `platform/` and `analysis/`,
e.g. `git archive OLD platform analysis | tar -x -C DIR`), each round also runs that tree's
`hcsf --help` and `hcsf analyze --help` (through the same `entry` as the console script, its
source roots first on the path), so that a change is measured before and after in one run.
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

ROUNDS = int(os.environ.get("BENCH_ROUNDS", "10"))
IMPORTS = "import typer, sqlalchemy.orm, pydantic_settings"
GOALS = {  # command: (baseline, most seconds over its median)
    "hcsf --help": ("python -c pass", 0.5),
    "hcsf --help (before)": ("python -c pass", 0.5),
    "hcsf analyze --help (before)": ("python -c pass", 0.5),
    "hcsf analyze --help": ("python -c pass", 0.5),
    "hcsf participant add": (f'python -c "{IMPORTS}"', 0.3),
    "hcsf assign": (f'python -c "{IMPORTS}"', 0.3),
}


def hcsf_command() -> list[str]:
    """The `hcsf` console script beside this Python (what a lab runs), else `python -m hcsf.cli`."""
    script = Path(sys.executable).parent / "hcsf"
    return [str(script)] if script.exists() else [sys.executable, "-m", "hcsf.cli"]


def before_runs(folder: str, env: dict[str, str]) -> dict[str, tuple[list[str], dict[str, str]]]:
    """The older tree's help pages, each with the environment that puts that tree first."""
    roots = [str(Path(folder) / "platform"), str(Path(folder) / "analysis")]
    env = {**env, "PYTHONPATH": os.pathsep.join(roots)}
    launch = [
        sys.executable,
        "-c",
        "import sys; from hcsf.cli import entry; sys.argv[0] = 'hcsf'; entry()",
    ]
    return {
        "hcsf --help (before)": ([*launch, "--help"], env),
        "hcsf analyze --help (before)": ([*launch, "analyze", "--help"], env),
    }


def timed(argv: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall-clock and CPU (user + system) seconds of one process from start to exit; a failure
    stops the benchmark. CPU time moves much less than wall time when other work shares the
    cores, so both are reported."""
    with tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        elapsed = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            err.seek(0)
            message = err.read().decode(errors="replace").strip()
            raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}): {message}")
    return elapsed, usage.ru_utime + usage.ru_stime


def main() -> None:
    hcsf = hcsf_command()
    folder = Path(tempfile.mkdtemp(prefix="hcsf-bench-cli-"))
    env = {
        **os.environ,
        "HCSF_DATABASE_URL": f"sqlite:///{folder / 'study.sqlite'}",
        "HCSF_OPERATOR": "bench",
    }
    # As a lab's install runs: byte code cached (pip compiles site-packages; this tree's modules
    # are compiled by the untimed warm-up below, even where PYTHONDONTWRITEBYTECODE is set).
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    for warm_up in (
        ["db", "upgrade"],
        ["participant", "add", "W000", "--skill", "2"],
        ["assign", "W000"],
    ):
        subprocess.run([*hcsf, *warm_up], env=env, check=True, capture_output=True)
    before = os.environ.get("BENCH_CLI_BEFORE")
    extra = before_runs(before, env) if before else {}
    if before:
        for argv, before_env in extra.values():  # compile the older tree's byte code, untimed
            subprocess.run(argv, env=before_env, check=True, capture_output=True)
    load_before = os.getloadavg()
    times: dict[str, list[float]] = {}
    cpu: dict[str, list[float]] = {}
    for k in range(1, ROUNDS + 1):
        code, skill = f"B{k:03d}", str(1 + k % 5)
        runs = {
            "python -c pass": [sys.executable, "-c", "pass"],
            f'python -c "{IMPORTS}"': [sys.executable, "-c", IMPORTS],
            "hcsf --help": [*hcsf, "--help"],
            "hcsf analyze --help": [*hcsf, "analyze", "--help"],
            "hcsf participant add": [*hcsf, "participant", "add", code, "--skill", skill],
            "hcsf assign": [*hcsf, "assign", code],
        }
        timed_runs = {name: (argv, env) for name, argv in runs.items()} | extra
        for name, (argv, run_env) in timed_runs.items():
            wall, used = timed(argv, run_env)
            times.setdefault(name, []).append(wall)
            cpu.setdefault(name, []).append(used)
    load_after = os.getloadavg()
    shutil.rmtree(folder)

    medians = {name: statistics.median(t) for name, t in times.items()}
    cpu_medians = {name: statistics.median(t) for name, t in cpu.items()}
    print(f"{'process':<62}{'wall median s':>14}{'min':>7}{'max':>7}{'CPU median s':>14}")
    for name, t in times.items():
        print(
            f"{name:<62}{medians[name]:>14.3f}{min(t):>7.3f}{max(t):>7.3f}"
            f"{cpu_medians[name]:>14.3f}"
        )
    print()
    goals = {}
    for name, (baseline, budget) in GOALS.items():
        if name not in medians:  # an older tree's page, not asked for
            continue
        over = medians[name] - medians[baseline]
        cpu_over = cpu_medians[name] - cpu_medians[baseline]
        goals[name] = {
            "baseline": baseline,
            "budget_s": budget,
            "wall_over_s": over,
            "wall_ratio": medians[name] / medians[baseline],
            "cpu_over_s": cpu_over,
            "met_wall": over <= budget,
            "met_cpu": cpu_over <= budget,
        }
        print(
            f"{name:<22} over {baseline} (goal <= {budget:.1f} s): wall {over:+.3f} s "
            f"({'met' if over <= budget else 'NOT met'}), CPU {cpu_over:+.3f} s "
            f"({'met' if cpu_over <= budget else 'NOT met'})"
        )
    results = {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "load_average_1min": {"before": load_before[0], "after": load_after[0]},
        "hcsf": " ".join(hcsf),
        "before": before,
        "rounds": ROUNDS,
        "wall_s": times,
        "cpu_s": cpu,
        "wall_median_s": medians,
        "cpu_median_s": cpu_medians,
        "goals": goals,
    }
    print(f"load average (1 min): {load_before[0]:.2f} before, {load_after[0]:.2f} after")
    out = Path("out/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "cli.json").write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()

"""Benchmark: the whole `hcsf analyze` report on an 83-participant synthetic export
(~3 million steps): wall time and peak memory, without and with static images.

Baseline in the same run: a bare read of the same export (pyarrow + pandas), the floor
any analysis pays. Each measurement runs in a fresh subprocess that reports its own peak
resident memory (ru_maxrss of the Python process; Chromium's own memory during the image
export is not included, and a forked child's ru_maxrss would only echo the parent's).

    PYTHONPATH=platform:analysis python tests/bench/bench_analysis.py [--participants 83]

``--baseline-tree DIR`` also times the report of another source tree (DIR/platform and
DIR/analysis, e.g. ``git archive <commit> platform analysis | tar -x -C DIR``) on the same
export in the same run, alternating with this tree ``--rounds`` times, to compare a change
with the code before it on the same (shared) machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
GOALS = {"no_static": 60.0, "static": 120.0, "memory_gb": 4.0}

RUNNER = """
import json, resource, sys, time
t = time.perf_counter()
{body}
wall = time.perf_counter() - t
self_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print("BENCH" + json.dumps({{"wall_s": wall, "peak_mb": self_kb / 1024}}))
"""

BASELINE = """
import pandas as pd
from pathlib import Path
d = Path(sys.argv[1])
steps = pd.read_parquet(d / "steps.parquet")
others = [pd.read_csv(d / n, dtype=str, keep_default_na=False) for n in
          ("participants.csv", "sessions.csv", "events.csv", "responses.csv")]
print(len(steps), "steps", file=sys.stderr)
"""

ANALYZE = """
from hcsf.cli import app
app(["analyze", sys.argv[1], "--out", sys.argv[2], "--quiet", *sys.argv[3:]],
    standalone_mode=False)
"""


STAGES = """
from hcsf_analysis.report import ReportConfig, analyze
r = analyze(sys.argv[1], sys.argv[2], ReportConfig(static=False, progress=False))
print("STAGES" + json.dumps(r.seconds))
"""


def _stages(*args: str, tree: Path) -> dict[str, float]:
    """The in-process split of one report (metrics, statistics, figures, tables)."""
    proc = subprocess.run(
        [sys.executable, "-c", "import json, sys" + STAGES, *args],
        env=_env(tree),
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise SystemExit(f"benchmark step failed:\n{proc.stderr[-3000:]}")
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("STAGES"))
    return json.loads(line[6:])


def _env(tree: Path = REPO) -> dict[str, str]:
    env = dict(os.environ)
    paths = [str(tree / "platform"), str(tree / "analysis"), env.get("PYTHONPATH", "")]
    env["PYTHONPATH"] = os.pathsep.join(p for p in paths if p)
    return env


def _measure(body: str, *args: str, tree: Path = REPO) -> dict[str, float]:
    code = RUNNER.format(body=body)
    proc = subprocess.run(
        [sys.executable, "-c", code, *args], env=_env(tree), capture_output=True, text=True
    )
    if proc.returncode != 0:
        raise SystemExit(f"benchmark step failed:\n{proc.stderr[-3000:]}")
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("BENCH"))
    return json.loads(line[5:])


def _make_export(folder: Path, participants: int, seed: int) -> tuple[float, int]:
    sys.path[:0] = [str(REPO / "analysis")]
    from hcsf_analysis.synthetic import PAPER_SIZES, SyntheticConfig, synthetic_study, write_export

    scale = participants / sum(PAPER_SIZES.values())
    sizes = {g: max(2, round(n * scale)) for g, n in PAPER_SIZES.items()}
    t = time.perf_counter()
    study = synthetic_study(SyntheticConfig(sizes=sizes, seed=seed))
    write_export(study, folder)
    return time.perf_counter() - t, len(study.steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=83)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-static-only", action="store_true")
    parser.add_argument("--baseline-tree", type=Path, default=None)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    if args.baseline_tree is not None:
        compare(args)
        return
    with tempfile.TemporaryDirectory(prefix="bench_analysis_") as tmp:
        export, report = Path(tmp) / "export", Path(tmp) / "report"
        gen_s, n_steps = _make_export(export, args.participants, args.seed)
        size_mb = sum(f.stat().st_size for f in export.iterdir()) / 2**20
        base = _measure(BASELINE, str(export))
        plain = _measure(ANALYZE, str(export), str(report / "plain"), "--no-static")
        full = None if args.no_static_only else _measure(ANALYZE, str(export), str(report / "full"))
    rows = [("bare read of the export (baseline)", base), ("hcsf analyze --no-static", plain)]
    if full:
        rows.append(("hcsf analyze (PNG + SVG)", full))
    print(f"## analysis ({datetime.now(UTC):%Y-%m-%d %H:%M} UTC)")
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPU, Python {platform.python_version()}"
    )
    print(
        f"export: {args.participants} participants, {n_steps:,} steps, {size_mb:.0f} MiB "
        f"(generated in {gen_s:.1f} s)"
    )
    print("| run | wall (s) | peak RSS (MiB) |")
    print("|---|---|---|")
    for name, m in rows:
        print(f"| {name} | {m['wall_s']:.1f} | {m['peak_mb']:.0f} |")
    ok = plain["wall_s"] <= GOALS["no_static"] and plain["peak_mb"] / 1024 <= GOALS["memory_gb"]
    if full:
        ok &= full["wall_s"] <= GOALS["static"] and full["peak_mb"] / 1024 <= GOALS["memory_gb"]
    print(
        f"goals (≤{GOALS['no_static']:.0f} s, ≤{GOALS['static']:.0f} s with images, "
        f"≤{GOALS['memory_gb']:.0f} GB): {'met' if ok else 'NOT met'}"
    )


def compare(args: argparse.Namespace) -> None:
    """`hcsf analyze --no-static` of this tree and of ``--baseline-tree`` on one export,
    alternating, ``--rounds`` times each: the before/after of a change in one run."""
    with tempfile.TemporaryDirectory(prefix="bench_analysis_") as tmp:
        export, report = Path(tmp) / "export", Path(tmp) / "report"
        _, n_steps = _make_export(export, args.participants, args.seed)
        times: dict[str, list[dict[str, float]]] = {"before": [], "after": []}
        for i in range(args.rounds):
            for name, tree in (("before", args.baseline_tree), ("after", REPO)):
                out = str(report / f"{name}{i}")
                times[name].append(_measure(ANALYZE, str(export), out, "--no-static", tree=tree))
        split = {
            name: _stages(str(export), str(report / f"{name}-split"), tree=tree)
            for name, tree in (("before", args.baseline_tree), ("after", REPO))
        }
    print(f"## analysis before/after ({datetime.now(UTC):%Y-%m-%d %H:%M} UTC)")
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPU; export: {args.participants} "
          f"participants, {n_steps:,} steps; baseline tree {args.baseline_tree}")  # fmt: skip
    print("| tree | `hcsf analyze --no-static` wall (s), each round | peak RSS (MiB) |")
    print("|---|---|---|")
    for name, runs in times.items():
        walls = ", ".join(f"{m['wall_s']:.1f}" for m in runs)
        print(f"| {name} | {walls} | {max(m['peak_mb'] for m in runs):.0f} |")
    for name, stages in split.items():
        parts = ", ".join(f"{k} {v:.2f} s" for k, v in stages.items())
        print(f"in-process split, {name}: {parts}")
    best = {name: min(m["wall_s"] for m in runs) for name, runs in times.items()}
    print(f"ratio after/before (best of each): {best['after'] / best['before']:.2f}")


if __name__ == "__main__":
    main()

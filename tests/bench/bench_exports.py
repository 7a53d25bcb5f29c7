"""Benchmark: how many drawn studies the property test makes, exports and analyses, and the slowest.

Run with `make bench BENCH=exports`. Runs the slow property test of
tests/e2e/test_every_export_analysable.py (hypothesis draws small simulated studies with a
contact, filter faults, a paused, an aborted and an interrupted session and an unfinished
questionnaire; each is exported with `hcsf export` and analysed with `hcsf analyze`) and the
fixed-plan test of the fast lane, as one pytest process, and reports the test's own summary
line (studies generated and analysed, the slowest with its plan) and each test's duration.
Writes out/bench/exports.json.
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TEST = "tests/e2e/test_every_export_analysable.py"


def main() -> int:
    command = [sys.executable, "-m", "pytest", "-q", "-s", "--durations=0",
               "-p", "no:cacheprovider", TEST]  # fmt: skip
    start = time.perf_counter()
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    out = done.stdout + done.stderr
    if done.returncode != 0:
        print(out[-4000:])
        return done.returncode
    summary = re.search(r"^(\d+) studies generated, exported and analysed; slowest ([\d.]+) s: (.*)$",
                        out, re.M)  # fmt: skip
    durations = dict(
        (name, float(seconds))
        for seconds, name in re.findall(r"^([\d.]+)s call\s+\S+::(\w+)", out, re.M)
    )
    if summary is None:
        print(out[-4000:])
        return 1
    result = {
        "date": datetime.now(UTC).strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
        "command": " ".join(["python", *command[1:]]),
        "studies": int(summary.group(1)),
        "slowest_s": float(summary.group(2)),
        "slowest_plan": summary.group(3),
        "test_seconds": durations,
        "wall_s": round(wall, 1),
    }
    print(json.dumps(result, indent=2))
    target = ROOT / "out" / "bench" / "exports.json"
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

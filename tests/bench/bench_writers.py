"""Benchmark: N `hcsf assign` processes started at once on one SQLite file (default 20).

Run with `make bench BENCH=writers`. Each process is a real `python -m hcsf.cli assign`;
the baseline run is the same with the busy timeout cut to the old 10 s. Prints and writes
out/bench/writers.json: how many succeeded, the wall time, each process's time, whether the
allocations are contiguous and `audit verify` passes.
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

from sqlalchemy import select

from hcsf.protocol import load_protocol, packaged_protocol_dir
from hcsf.store import migrate
from hcsf.store.db import BUSY_TIMEOUT_S, make_engine, transaction
from hcsf.store.models import Assignment
from hcsf.store.participants import add_participant
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import verify_allocations

REPO_ROOT = Path(__file__).resolve().parents[2]
WRITERS = int(os.environ.get("BENCH_WRITERS", "20"))
RUN = (
    "import sys, hcsf.store.db as d; d.BUSY_TIMEOUT_S = {t}; "
    "from hcsf.cli import main; sys.exit(main(sys.argv[1:]))"
)


def run_writers(folder: Path, busy_timeout_s: int) -> dict:
    """Register WRITERS participants, then assign them all at once from WRITERS processes."""
    protocol = load_protocol(packaged_protocol_dir())
    db = folder / "study.sqlite"
    engine = make_engine(f"sqlite:///{db}")
    migrate.upgrade(engine)
    codes = [f"P{i:03d}" for i in range(1, WRITERS + 1)]
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "bench")
        for i, code in enumerate(codes):
            add_participant(s, study.id, code, 1 + i % 5, "bench")
    env = {**os.environ, "HCSF_DATABASE_URL": f"sqlite:///{db}", "HCSF_OPERATOR": "bench",
           "HCSF_PROTOCOL_DIR": str(packaged_protocol_dir()),
           "PYTHONPATH": os.pathsep.join([str(REPO_ROOT / "platform"), os.environ.get("PYTHONPATH", "")])}  # fmt: skip
    start = time.perf_counter()
    procs = [
        subprocess.Popen([sys.executable, "-c", RUN.format(t=busy_timeout_s), "assign", code],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for code in codes
    ]  # fmt: skip
    finished: dict[int, float] = {}
    while len(finished) < len(procs):  # each process's own finishing time
        for i, p in enumerate(procs):
            if i not in finished and p.poll() is not None:
                finished[i] = round(time.perf_counter() - start, 2)
        time.sleep(0.05)
    errors = [err.strip() for p in procs for _, err in [p.communicate()] if p.returncode]
    seconds = sorted(finished.values())
    wall = time.perf_counter() - start
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "bench")
        sequences = s.scalars(select(Assignment.sequence).order_by(Assignment.sequence)).all()
        problems = verify_allocations(s, protocol, study)
    engine.dispose()
    return {
        "busy_timeout_s": busy_timeout_s,
        "writers": WRITERS,
        "succeeded": WRITERS - len(errors),
        "errors": errors,
        "wall_s": round(wall, 1),
        "finished_after_s": seconds,
        "contiguous": list(sequences) == list(range(1, len(sequences) + 1)),
        "audit_verify_problems": len(problems),
    }


def main() -> None:
    results = {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "load_average_at_start": os.getloadavg()[0],
    }
    for name, timeout in (("baseline_10s", 10), ("default", BUSY_TIMEOUT_S)):
        with tempfile.TemporaryDirectory(prefix="hcsf-bench-writers-") as tmp:
            results[name] = run_writers(Path(tmp), timeout)
    print(json.dumps(results, indent=2))
    out = Path("out/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "writers.json").write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(main())

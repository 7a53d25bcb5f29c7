"""Concurrent writers queue: 20 `hcsf assign` processes started at once on one SQLite file."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sqlalchemy import select

from hcsf.protocol import packaged_protocol_dir
from hcsf.store import migrate
from hcsf.store.db import make_engine, transaction
from hcsf.store.models import Assignment, AuditLog
from hcsf.store.participants import add_participant
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import verify_allocations

REPO_ROOT = Path(__file__).resolve().parents[2]
WRITERS = 20

pytestmark = pytest.mark.slow


def test_twenty_parallel_assigns_all_succeed_in_sequence(tmp_path, protocol):
    db = tmp_path / "study.sqlite"
    engine = make_engine(f"sqlite:///{db}")
    migrate.upgrade(engine)
    codes = [f"P{i:03d}" for i in range(1, WRITERS + 1)]
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "tester")
        for i, code in enumerate(codes):
            add_participant(s, study.id, code, 1 + i % 5, "tester")
    env = {
        **os.environ,
        "HCSF_DATABASE_URL": f"sqlite:///{db}",
        "HCSF_PROTOCOL_DIR": str(packaged_protocol_dir()),
        "HCSF_OPERATOR": "tester",
        "PYTHONPATH": os.pathsep.join(
            [str(REPO_ROOT / "platform"), os.environ.get("PYTHONPATH", "")]
        ),
    }
    start = time.perf_counter()
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "hcsf.cli", "assign", code],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for code in codes
    ]
    results = [(p.wait(timeout=900), *p.communicate()) for p in procs]
    wall = time.perf_counter() - start
    print(f"{WRITERS} parallel assigns: {wall:.1f} s wall")  # the figure in docs/benchmarks.md
    assert [(rc, err) for rc, _, err in results] == [(0, "")] * WRITERS
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "tester")
        rows = s.scalars(select(Assignment).order_by(Assignment.sequence)).all()
        numbers = sorted(
            a.detail["allocation_number"]
            for a in s.scalars(select(AuditLog).where(AuditLog.action == "assignment"))
        )
        problems = verify_allocations(s, protocol, study)
    assert [r.sequence for r in rows] == list(range(1, WRITERS + 1))
    assert numbers == list(range(WRITERS))
    assert sorted(r.participant_id for r in rows) == list(range(1, WRITERS + 1))
    assert problems == []

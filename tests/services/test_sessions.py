"""The session use cases: the one start check (sweep, then the store's rules), the run lookup of
an audit row, and the run list with dead runners marked."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from hcsf.errors import HcsfError
from hcsf.services.sessions import check_start, listed_runs, record_run_event, sweep_interrupted
from hcsf.store.db import read_only
from hcsf.store.models import AuditLog
from hcsf.store.session_models import SessionRun
from tests.store.helpers import make_run


def _run(engine, run_id: int) -> SessionRun:
    with read_only(engine) as s:
        return s.get(SessionRun, run_id)


def test_a_start_marks_a_dead_runners_run_interrupted_before_it_checks(
    engine, protocol, lrsf_participant
):
    run_id = make_run(engine, lrsf_participant, "P001", 1, "lrsf")  # running, no runner holds it
    told: list[list[int]] = []
    start = check_start(engine, protocol, "P001", 2, "alice", swept=told.append)
    assert told == [[run_id]] and start.interrupted == [run_id]
    assert (start.code, start.number, start.condition) == ("P001", 2, "lrsf")
    assert _run(engine, run_id).status == "interrupted"  # so session 1 counts as driven
    with read_only(engine) as s:
        assert (
            s.scalar(select(SessionRun.id).where(SessionRun.session == 2)) is None
        )  # checked only


def test_a_refused_start_still_says_what_it_swept(engine, protocol, lrsf_participant):
    run_id = make_run(engine, lrsf_participant, "P001", 1, "lrsf")
    told: list[list[int]] = []
    with pytest.raises(HcsfError, match="no participant 'P404'"):
        check_start(engine, protocol, "P404", 1, "alice", swept=told.append)
    assert told == [[run_id]]
    assert sweep_interrupted(engine, protocol, "alice") == []  # nothing left to sweep


def test_a_run_event_names_the_run_once_it_is_open(engine, protocol, lrsf_participant):
    assert record_run_event(engine, protocol, "P001", 1, "session_paused", "alice", t=1.5) is None
    run_id = make_run(engine, lrsf_participant, "P001", 1, "lrsf")
    assert record_run_event(engine, protocol, "P001", 1, "session_paused", "bob", t=2.0) == run_id
    with read_only(engine) as s:
        rows = s.scalars(select(AuditLog).where(AuditLog.action == "session_paused")).all()
    seen = [(r.actor, r.detail["session_run_id"], r.detail["t"], r.detail["session_number"])
            for r in rows]  # fmt: skip
    assert seen == [
        ("alice", None, 1.5, 1),
        ("bob", run_id, 2.0, 1),
    ]


def test_the_run_list_marks_a_run_without_a_runner(engine, protocol, lrsf_participant):
    run_id = make_run(engine, lrsf_participant, "P001", 1, "lrsf")
    [listed] = listed_runs(engine, protocol)
    assert listed.run.id == run_id and listed.orphan
    sweep_interrupted(engine, protocol, "alice")
    [listed] = listed_runs(engine, protocol)
    assert listed.run.status == "interrupted" and not listed.orphan

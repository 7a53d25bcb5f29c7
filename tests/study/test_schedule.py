"""The study's session rules: a group first, sessions in order, each under the group's condition."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from hcsf.store.db import transaction
from hcsf.store.models import AuditLog
from hcsf.store.participants import add_participant
from hcsf.store.sessions import SessionError, finish_session, record_events
from hcsf.store.studies import ensure_study
from hcsf.study.schedule import ScheduleError, condition_to_drive, first_missing, start_session


def _study(s, protocol):
    return ensure_study(s, protocol, "t")


def test_the_rules_without_a_database(protocol) -> None:
    assert first_missing(protocol, 3, {1}) == 2 and first_missing(protocol, 3, {1, 2}) is None
    assert condition_to_drive(protocol, "P1", 2, "hcsf", {1}) == "hcsf"
    assert condition_to_drive(protocol, "P1", 3, "hcsf", {1, 2}) == "unassisted"
    with pytest.raises(ScheduleError, match="comes after session 2, not yet driven"):
        condition_to_drive(protocol, "P1", 3, "hcsf", {1})
    with pytest.raises(ScheduleError, match="'P1' has no group yet"):
        condition_to_drive(protocol, "P1", 1, None, set())


def test_sessions_run_in_order_with_the_protocols_conditions(engine, protocol, lrsf_participant):
    conditions = []
    for number in (1, 2, 3):
        with transaction(engine) as s:
            run = start_session(s, protocol, _study(s, protocol), "P001", number, "embedded", "op")
            record_events(
                s, run.id, [(10.0, "collision", None), (10.0, "reset", None), (80.5, "lap", 80.5)]
            )
            finish_session(s, run.id, "completed", protocol.session(number).duration_s, "op")
            conditions.append(run.condition)
    assert conditions == ["unassisted", "lrsf", "unassisted"]
    with transaction(engine) as s:
        actions = s.scalars(
            select(AuditLog.action).where(AuditLog.action.like("session_%")).order_by(AuditLog.id)
        ).all()
    assert actions == ["session_start", "session_stop"] * 3


def test_a_session_is_never_rerun_or_skipped(engine, protocol, lrsf_participant):
    with pytest.raises(SessionError, match="after session 1"), transaction(engine) as s:
        start_session(s, protocol, _study(s, protocol), "P001", 2, "embedded", "op")
    with transaction(engine) as s:
        run = start_session(s, protocol, _study(s, protocol), "P001", 1, "embedded", "op")
        finish_session(s, run.id, "interrupted", 120.0, "op")
    with (
        pytest.raises(
            SessionError, match="already started \\(interrupted\\); a session is never re-run"
        ),
        transaction(engine) as s,
    ):
        start_session(s, protocol, _study(s, protocol), "P001", 1, "embedded", "op")
    with pytest.raises(SessionError, match="already interrupted"), transaction(engine) as s:
        finish_session(s, run.id, "completed", 300.0, "op")


def test_an_unassigned_participant_cannot_drive(engine, protocol, lrsf_participant):
    with transaction(engine) as s:
        add_participant(s, lrsf_participant, "P002", 3, "t")
    with pytest.raises(SessionError, match="no group yet"), transaction(engine) as s:
        start_session(s, protocol, _study(s, protocol), "P002", 1, "embedded", "op")

"""Session runs, events and answers: never re-run, conditions from the group, answers idempotent."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from hcsf.store.db import transaction
from hcsf.store.models import AuditLog, QuestionnaireResponse
from hcsf.store.participants import add_participant
from hcsf.store.sessions import (
    SessionError,
    finish_session,
    record_answers,
    record_events,
    start_session,
)
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import override


@pytest.fixture
def lrsf_participant(engine, protocol):
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "t")
        add_participant(s, study.id, "P001", 2, "t")
        override(s, protocol, study, "P001", "lrsf", "test fixture", "t")
    return study.id


def _study(s, protocol):
    return ensure_study(s, protocol, "t")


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


def test_answers_are_idempotent_and_never_overwritten(engine, protocol, lrsf_participant):
    page = {"agency_aff": 4, "agency_neg": 2}
    with transaction(engine) as s:
        assert record_answers(s, protocol, _study(s, protocol), "P001", 1, page) == 2
    with transaction(engine) as s:  # a double submit after a reload
        assert record_answers(s, protocol, _study(s, protocol), "P001", 1, page) == 0
    with pytest.raises(SessionError, match="already answered 4"), transaction(engine) as s:
        record_answers(
            s, protocol, _study(s, protocol), "P001", 1, {"agency_aff": 5, "comfort_aff": 3}
        )
    with transaction(engine) as s:
        stored = {r.item_id: r.rating for r in s.scalars(select(QuestionnaireResponse))}
    assert stored == page  # the refused page added nothing, not even its new item


@pytest.mark.parametrize(
    ("session", "ratings", "message"),
    [
        (1, {"trustworthiness_aff": 4}, "not asked after session 1"),
        (2, {"agency_aff": 6}, "must be an integer 1–5"),
        (2, {"agency_aff": True}, "must be an integer 1–5"),
        (4, {"agency_aff": 3}, "unknown session 4"),
    ],
)
def test_bad_answers_are_refused(engine, protocol, lrsf_participant, session, ratings, message):
    with pytest.raises(Exception, match=message), transaction(engine) as s:
        record_answers(s, protocol, _study(s, protocol), "P001", session, ratings)


def test_unknown_event_kinds_and_statuses_are_refused(engine, protocol, lrsf_participant):
    with transaction(engine) as s:
        run_id = start_session(s, protocol, _study(s, protocol), "P001", 1, "embedded", "op").id
    with pytest.raises(SessionError, match="event kind 'spin'"), transaction(engine) as s:
        record_events(s, run_id, [(1.0, "spin", None)])
    with pytest.raises(SessionError, match="status 'done'"), transaction(engine) as s:
        finish_session(s, run_id, "done", 1.0, "op")

"""Storing session runs, events and answers: never re-run, audited, answers idempotent.

Runs are opened the way the study opens them (:func:`hcsf.study.schedule.start_session`);
the study's rules themselves are tested in tests/study/test_schedule.py.
"""

from __future__ import annotations

import pytest
from sqlalchemy import select

from hcsf.store.db import transaction
from hcsf.store.models import AuditLog
from hcsf.store.participants import get_participant
from hcsf.store.session_models import QuestionnaireResponse
from hcsf.store.sessions import (
    SessionError,
    driven_sessions,
    finish_session,
    open_run,
    record_answers,
    record_events,
)
from hcsf.store.studies import ensure_study
from hcsf.study.schedule import start_session


def _study(s, protocol):
    return ensure_study(s, protocol, "t")


def test_a_run_is_stored_and_audited_and_never_stored_twice(engine, protocol, lrsf_participant):
    with transaction(engine) as s:
        study = _study(s, protocol)
        participant = get_participant(s, study.id, "P001")
        run = open_run(s, study, participant, 1, "unassisted", "embedded", "op")
        assert (run.status, run.condition, run.rig) == ("running", "unassisted", "embedded")
        assert driven_sessions(s, participant.id) == set()  # running is not yet driven
    with pytest.raises(SessionError, match="never re-run"), transaction(engine) as s:
        study = _study(s, protocol)
        open_run(s, study, get_participant(s, study.id, "P001"), 1, "lrsf", "embedded", "op")
    with transaction(engine) as s:
        finish_session(s, run.id, "aborted", 12.5, "op")
        assert driven_sessions(s, get_participant(s, run.study_id, "P001").id) == {1}
        actions = s.scalars(select(AuditLog.action).order_by(AuditLog.id)).all()
    assert actions[-2:] == ["session_start", "session_stop"]
    with pytest.raises(SessionError, match="already aborted"), transaction(engine) as s:
        finish_session(s, run.id, "completed", 300.0, "op")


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

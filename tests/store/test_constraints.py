"""The schema itself refuses bad rows, whatever code writes them (SQLite and PostgreSQL)."""

from __future__ import annotations

import pytest
from sqlalchemy import text, update
from sqlalchemy.exc import DBAPIError, IntegrityError

from hcsf.store.db import transaction
from hcsf.store.models import AuditLog, Participant
from hcsf.store.session_models import QuestionnaireResponse, SessionRun


def _participant(engine, study_id: str, code: str = "P001", skill: int = 2) -> int:
    with transaction(engine) as s:
        p = Participant(study_id=study_id, code=code, skill=skill)
        s.add(p)
        s.flush()
        return p.id


def _refused(engine, *rows) -> None:
    with pytest.raises((IntegrityError, DBAPIError)), transaction(engine) as s:
        s.add_all(rows)
        s.flush()


def test_skill_must_be_one_to_five(engine, study_id):
    _refused(engine, Participant(study_id=study_id, code="P9", skill=6))
    _refused(engine, Participant(study_id=study_id, code="P9", skill=0))


def test_participant_codes_are_unique_per_study(engine, study_id):
    _participant(engine, study_id)
    _refused(engine, Participant(study_id=study_id, code="P001", skill=3))


def test_one_response_per_participant_session_item_and_rating_range(engine, study_id):
    pid = _participant(engine, study_id)
    ok = dict(study_id=study_id, participant_id=pid, session=1, item_id="agency_aff")
    with transaction(engine) as s:
        s.add(QuestionnaireResponse(**ok, rating=4))
    _refused(engine, QuestionnaireResponse(**ok, rating=2))
    _refused(engine, QuestionnaireResponse(**{**ok, "item_id": "comfort_aff"}, rating=6))
    _refused(engine, QuestionnaireResponse(**{**ok, "item_id": "comfort_aff"}, rating=0))
    _refused(engine, QuestionnaireResponse(**{**ok, "item_id": "no_such_item"}, rating=3))


def test_session_numbers_and_conditions_come_from_the_protocol(engine, study_id):
    pid = _participant(engine, study_id)
    run = dict(study_id=study_id, participant_id=pid, condition="unassisted", rig="embedded")
    _refused(engine, SessionRun(**run, session=4))
    _refused(engine, SessionRun(**{**run, "condition": "placebo"}, session=1))
    _refused(engine, QuestionnaireResponse(study_id=study_id, participant_id=pid, session=7,
                                           item_id="agency_aff", rating=3))  # fmt: skip
    with transaction(engine) as s:
        s.add(SessionRun(**run, session=1))
    _refused(engine, SessionRun(**run, session=1))  # a session is never re-run


def test_a_condition_code_that_reads_as_missing_is_refused(engine, study_id):
    with pytest.raises((IntegrityError, DBAPIError)), engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO condition (study_id, code, label, filter) VALUES (:s, 'None', 'x', 'none')"
            ),
            {"s": study_id},
        )


def test_audit_log_is_append_only(engine, study_id):
    with transaction(engine) as s:
        s.add(AuditLog(actor="t", action="note", study_id=study_id, detail={}))
    with pytest.raises(DBAPIError, match="append-only"), engine.begin() as conn:
        conn.execute(update(AuditLog).values(actor="someone else"))
    with pytest.raises(DBAPIError, match="append-only"), engine.begin() as conn:
        conn.execute(text("DELETE FROM audit_log"))
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM audit_log WHERE actor = 't'")).scalar() == 1

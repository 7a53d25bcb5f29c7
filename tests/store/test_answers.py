"""Answers saved tap by tap, on SQLite and PostgreSQL: stored once per answer id, changeable
(and audited) until the questionnaire is finished, final after."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

from hcsf.errors import HcsfError
from hcsf.store.answers import (
    AnswerConflict,
    AnswerError,
    asked_items,
    finish_questionnaire,
    questionnaire_state,
    save_answer,
)
from hcsf.store.db import transaction
from hcsf.store.models import AnswerTap, AuditLog, QuestionnaireResponse
from hcsf.store.participants import get_participant
from hcsf.store.progress import participant_progress
from hcsf.store.sessions import record_answers
from hcsf.store.studies import ensure_study


def _save(engine, protocol, study_id, item, rating, answer_id, number=1):
    with transaction(engine) as s:
        return save_answer(s, protocol, study_id, "P001", number, item, rating, answer_id, "tablet")


def test_a_tap_is_stored_once_changed_with_its_history_and_final_once_finished(
    engine, protocol, study_id, lrsf_participant
):
    items = asked_items(protocol, 1)
    assert _save(engine, protocol, study_id, items[0], 2, "tap-00001").outcome == "new"
    assert _save(engine, protocol, study_id, items[0], 2, "tap-00001").outcome == "repeat"
    assert _save(engine, protocol, study_id, items[0], 4, "tap-00002").outcome == "changed"
    late = _save(engine, protocol, study_id, items[0], 2, "tap-00001")  # a late retry
    assert (late.outcome, late.rating) == ("repeat", 4)
    assert _save(engine, protocol, study_id, items[0], 4, "tap-00003").outcome == "unchanged"
    with pytest.raises(AnswerConflict, match="already used for another answer"):
        _save(engine, protocol, study_id, items[1], 4, "tap-00003")
    with transaction(engine) as s:
        taps = s.scalars(select(AnswerTap).order_by(AnswerTap.tapped_at)).all()
        assert [(t.rating, t.previous_rating) for t in taps] == [(2, None), (4, 2), (4, 4)]
        changed = s.scalars(select(AuditLog).where(AuditLog.action == "answer_changed")).all()
        assert [(c.detail["previous"], c.detail["rating"]) for c in changed] == [(2, 4)]
    with (
        pytest.raises(AnswerConflict, match=r"7 of 8 items are not answered"),
        transaction(engine) as s,
    ):
        finish_questionnaire(s, protocol, study_id, "P001", 1, "tablet")
    for k, item in enumerate(items[1:], 1):
        _save(engine, protocol, study_id, item, 1 + k % 5, f"tap-1{k:04d}")
    with transaction(engine) as s:
        assert finish_questionnaire(s, protocol, study_id, "P001", 1, "tablet") is True
        assert finish_questionnaire(s, protocol, study_id, "P001", 1, "tablet") is False
        state = questionnaire_state(s, protocol, study_id, "P001", 1)
        assert state.finished and state.missing == [] and state.ratings[items[0]] == 4
        assert participant_progress(s, protocol, study_id, "P001")[0].questionnaire_done
    for rating in (1, 4):  # a new rating and the stored one: after Finish every tap is refused
        with pytest.raises(AnswerConflict, match="is finished: this link takes no more answers"):
            _save(engine, protocol, study_id, items[0], rating, f"tap-2000{rating}")
    with transaction(engine) as s:
        assert s.scalar(select(func.count()).select_from(AnswerTap)) == len(items) + 2


def test_a_refused_answer_writes_nothing(engine, protocol, study_id, lrsf_participant):
    filter_item = next(i for i in asked_items(protocol, 2) if i not in asked_items(protocol, 1))
    for item, rating, answer_id, message in [
        (filter_item, 3, "tap-00001", "is not asked after session 1"),
        (asked_items(protocol, 1)[0], 6, "tap-00001", "must be an integer 1–5"),
        (asked_items(protocol, 1)[0], True, "tap-00001", "must be an integer 1–5"),
        (asked_items(protocol, 1)[0], 3, "short", "answer_id must be 8–64 characters"),
    ]:
        with pytest.raises(AnswerError, match=message):
            _save(engine, protocol, study_id, item, rating, answer_id)
    with transaction(engine) as s:
        for model in (QuestionnaireResponse, AnswerTap):
            assert s.scalar(select(func.count()).select_from(model)) == 0


def test_the_answer_id_is_the_primary_key_that_a_race_meets(
    engine, protocol, study_id, lrsf_participant
):
    """Two transactions that both saw no tap with this id: the second insert is refused by the
    database itself (the web layer then runs the request once more: a repeat)."""
    item = asked_items(protocol, 1)[0]
    _save(engine, protocol, study_id, item, 2, "tap-00001")
    with pytest.raises(IntegrityError), transaction(engine) as s:
        person = get_participant(s, study_id, "P001")
        s.add(AnswerTap(answer_id="tap-00001", study_id=study_id, participant_id=person.id,
                        session=1, item_id=item, rating=3))  # fmt: skip
        s.flush()


def test_a_whole_page_that_completes_the_questionnaire_finishes_it(
    engine, protocol, lrsf_participant
):
    items = asked_items(protocol, 1)
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "t")
        record_answers(s, protocol, study, "P001", 1, {i: 3 for i in items[:4]})
        assert not questionnaire_state(s, protocol, study.id, "P001", 1).finished
        record_answers(s, protocol, study, "P001", 1, {i: 3 for i in items})
        assert questionnaire_state(s, protocol, study.id, "P001", 1).finished


def test_taps_in_one_transaction_read_each_other_and_what_the_orm_added(
    engine, protocol, study_id, lrsf_participant
):
    """The tap path reads and writes the tables directly; within one transaction it still
    sees its own earlier taps and rows the ORM has added but not yet flushed."""
    items = asked_items(protocol, 1)
    with transaction(engine) as s:
        person = get_participant(s, study_id, "P001")
        s.add(QuestionnaireResponse(study_id=study_id, participant_id=person.id, session=1,
                                    item_id=items[0], rating=2))  # fmt: skip
        changed = save_answer(s, protocol, study_id, "P001", 1, items[0], 5, "tap-00001", "t")
        assert (changed.outcome, changed.answered) == ("changed", 1)
        again = save_answer(s, protocol, study_id, "P001", 1, items[0], 5, "tap-00001", "t")
        assert (again.outcome, again.rating) == ("repeat", 5)
        new = save_answer(s, protocol, study_id, "P001", 1, items[1], 3, "tap-00002", "t")
        assert (new.outcome, new.answered, new.asked) == ("new", 2, len(items))
        assert questionnaire_state(s, protocol, study_id, "P001", 1).ratings == {
            items[0]: 5,
            items[1]: 3,
        }
    with transaction(engine) as s:
        taps = s.scalars(select(AnswerTap).order_by(AnswerTap.answer_id)).all()
        assert [(t.item_id, t.rating, t.previous_rating) for t in taps] == [
            (items[0], 5, 2),
            (items[1], 3, None),
        ]
        audit = s.scalars(select(AuditLog).where(AuditLog.action == "answer_changed")).one()
        assert (audit.participant_id, audit.detail["previous"], audit.detail["rating"]) == (
            person.id,
            2,
            5,
        )


def test_an_unknown_participant_is_refused_naming_the_code(engine, protocol, study_id):
    item = asked_items(protocol, 1)[0]
    with pytest.raises(HcsfError, match="no participant 'P404'"), transaction(engine) as s:
        save_answer(s, protocol, study_id, "P404", 1, item, 3, "tap-00001", "t")
    with pytest.raises(HcsfError, match="no participant 'P404'"), transaction(engine) as s:
        questionnaire_state(s, protocol, study_id, "P404", 1)

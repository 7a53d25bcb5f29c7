"""Answers saved tap by tap, on SQLite and PostgreSQL: stored once per answer id, the last tap
by time kept whatever order taps arrive in, changeable (and audited) until the questionnaire
is finished, final after."""

from __future__ import annotations

import random
from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

from hcsf.errors import HcsfError
from hcsf.store.answers import (
    AnswerConflict,
    AnswerError,
    Tap,
    asked_items,
    finish_questionnaire,
    questionnaire_state,
    save_answer,
    tap_made_at,
)
from hcsf.store.db import transaction
from hcsf.store.models import AuditLog
from hcsf.store.participants import get_participant
from hcsf.store.progress import participant_progress
from hcsf.store.session_models import AnswerTap, QuestionnaireResponse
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


# --- two tablets on one link: the last tap by time wins ---------------------------------------

T0 = datetime(2026, 12, 22, 10, 0, tzinfo=UTC)


def _tap(engine, protocol, study_id, item, rating, answer_id, device, seconds):
    """A tap of `device` made `seconds` after T0 (whenever it arrives)."""
    tap = Tap(device, T0 + timedelta(seconds=seconds))
    with transaction(engine) as s:
        return save_answer(s, protocol, study_id, "P001", 1, item, rating, answer_id, "tablet", tap)


def _stored(engine, protocol, study_id) -> dict[str, int]:
    with transaction(engine) as s:
        return questionnaire_state(s, protocol, study_id, "P001", 1).ratings


def test_an_older_tap_arriving_late_never_overwrites_a_newer_one(
    engine, protocol, study_id, lrsf_participant
):
    """Tablet A was offline: its taps at 10 s and 30 s reach the server after B's at 20 s and
    40 s. Each is kept in the history; only a newer one replaces the stored rating."""
    item = asked_items(protocol, 1)[0]
    assert _tap(engine, protocol, study_id, item, 5, "tap-b0020", "dB", 20).outcome == "new"
    late = _tap(engine, protocol, study_id, item, 2, "tap-a0010", "dA", 10)
    assert (late.outcome, late.rating, late.ratings) == ("older", 5, {item: 5})
    assert _tap(engine, protocol, study_id, item, 3, "tap-a0030", "dA", 30).outcome == "changed"
    assert _tap(engine, protocol, study_id, item, 3, "tap-b0040", "dB", 40).outcome == "unchanged"
    assert _tap(engine, protocol, study_id, item, 1, "tap-a0035", "dA", 35).outcome == "older"
    assert _stored(engine, protocol, study_id) == {item: 3}
    with transaction(engine) as s:
        taps = s.scalars(select(AnswerTap).order_by(AnswerTap.made_at)).all()
        assert [(t.device_id, t.rating, t.previous_rating, t.outcome) for t in taps] == [
            ("dA", 2, 5, "older"),
            ("dB", 5, None, "new"),
            ("dA", 3, 5, "changed"),
            ("dA", 1, 3, "older"),
            ("dB", 3, 3, "unchanged"),
        ]
        changed = s.scalars(select(AuditLog).where(AuditLog.action == "answer_changed")).all()
        assert [
            (c.detail["previous"], c.detail["rating"], c.detail["device"]) for c in changed
        ] == [(5, 3, "dA")]


def test_a_same_rating_tapped_again_is_the_newest_tap_an_older_change_cannot_undo(
    engine, protocol, study_id, lrsf_participant
):
    """A taps 3 at 10 s and 3 again at 30 s; B's 5, made offline at 20 s, arrives last: the
    participant's last tap was the 3 at 30 s, so 3 stays."""
    item = asked_items(protocol, 1)[0]
    _tap(engine, protocol, study_id, item, 3, "tap-a0010", "dA", 10)
    assert _tap(engine, protocol, study_id, item, 3, "tap-a0030", "dA", 30).outcome == "unchanged"
    assert _tap(engine, protocol, study_id, item, 5, "tap-b0020", "dB", 20).outcome == "older"
    assert _stored(engine, protocol, study_id) == {item: 3}


@pytest.mark.parametrize("seed", range(4))
def test_whatever_order_taps_arrive_in_each_item_keeps_its_last_tap_by_time(
    engine, protocol, study_id, lrsf_participant, seed
):
    """40 taps of two devices on 3 items, delivered in a shuffled order (offline spells, slow
    retries), some twice: every tap is stored once, and every item has its latest tap's rating."""
    rng = random.Random(seed)
    items = asked_items(protocol, 1)[:3]
    taps = [(f"tap-{k:05d}", rng.choice(items), rng.randint(1, 5), rng.choice(["dA", "dB"]), k)
            for k in range(40)]  # fmt: skip
    arrivals = taps + rng.sample(taps, 10)  # ten retries
    rng.shuffle(arrivals)
    for answer_id, item, rating, device, seconds in arrivals:
        _tap(engine, protocol, study_id, item, rating, answer_id, device, seconds)
    last = {item: rating for _, item, rating, _, _ in taps}  # taps are in time order
    assert _stored(engine, protocol, study_id) == last
    with transaction(engine) as s:
        stored = s.execute(select(AnswerTap.answer_id, AnswerTap.rating, AnswerTap.device_id))
        assert sorted(tuple(r) for r in stored) == sorted((a, r, d) for a, _, r, d, _ in taps)


def test_a_tap_time_in_the_future_or_before_its_link_is_refused():
    link_opened = T0
    received = T0 + timedelta(minutes=5)
    assert tap_made_at(received, 1500, link_opened) == received - timedelta(milliseconds=1500)
    assert tap_made_at(received, 300_000, link_opened) == link_opened
    with pytest.raises(
        AnswerError, match="age_ms -1 is negative: a tap cannot be made in the future"
    ):
        tap_made_at(received, -1, link_opened)
    with pytest.raises(AnswerError, match=r"before its tablet link was opened \(300000 ms ago\)"):
        tap_made_at(received, 300_001, link_opened)
    with pytest.raises(AnswerError, match="before its tablet link was opened"):
        tap_made_at(received, 10**15, link_opened)  # absurd ages too, without overflowing


def test_a_second_tablet_on_a_questionnaire_is_audited_once(
    engine, protocol, study_id, lrsf_participant
):
    items = asked_items(protocol, 1)
    _tap(engine, protocol, study_id, items[0], 3, "tap-a0001", "dA", 1)
    _tap(engine, protocol, study_id, items[1], 3, "tap-a0002", "dA", 2)
    _tap(engine, protocol, study_id, items[2], 4, "tap-b0003", "dB", 3)
    _tap(engine, protocol, study_id, items[3], 4, "tap-b0004", "dB", 4)
    _tap(engine, protocol, study_id, items[4], 4, "tap-a0005", "dA", 5)
    with transaction(engine) as s:
        joined = s.scalars(select(AuditLog).where(AuditLog.action == "tablet_joined")).all()
        assert [(j.actor, j.detail["device"], j.detail["devices_before"]) for j in joined] == [
            ("tablet", "dB", ["dA"])
        ]

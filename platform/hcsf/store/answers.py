"""Questionnaire answers saved one tap at a time, changeable until the questionnaire is finished.

Each answer the tablet sends carries its own id (`answer_id`, made by the tablet): the first
time an id arrives it is stored, and every later arrival of the same id (a retry after a
dropped connection, a double send) is a no-op. Each tap also carries the tablet's device id
and when it was made (`Tap.made_at`, on the server's clock: the web layer turns the tablet's
"made this long ago" into an instant, so tablets whose clocks disagree are ordered alike).
**Last tap wins by time**: a tap older than the one that gave the stored rating is kept in
the history (outcome `older`) but never replaces it, so a tap made offline on one tablet
cannot undo a newer tap made on another when it is finally sent. `answer_tap` keeps every
tap (device, instant, rating, the rating it found, outcome): a changed answer is audited
there and in the audit log, and the first tap of a second tablet on a questionnaire is
audited as `tablet_joined`. Once every item is answered the participant finishes the
questionnaire (`finish_questionnaire`): from then on its answers are final and every tap is
refused.
"""

from __future__ import annotations

import re
import uuid
from dataclasses import dataclass, field
from datetime import datetime, timedelta

from sqlalchemy import bindparam, func, insert, select, update
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol
from hcsf.store import audit
from hcsf.store.accounts import aware
from hcsf.store.base import utcnow
from hcsf.store.models import Participant
from hcsf.store.participants import get_participant
from hcsf.store.session_models import AnswerTap, QuestionnaireFinish, QuestionnaireResponse

ANSWER_ID = re.compile(r"[A-Za-z0-9_-]{8,64}")
"""What a tablet's answer id looks like: a UUID, or any 8–64 URL-safe characters."""

RATINGS = range(1, 6)
PAGE_DEVICE = "page"
"""The device of answers from the page without script (whole pages, made when submitted)."""


class AnswerError(HcsfError):
    """An answer, or finishing a questionnaire, is refused; nothing was written."""


class AnswerConflict(AnswerError):
    """Refused because of what is stored already: the questionnaire is finished, an answer
    id was used for another answer, or items are still unanswered."""


@dataclass(frozen=True)
class QuestionnaireState:
    """One participant's questionnaire after one session: what is asked and what is stored."""

    session: int
    items: tuple[str, ...]
    ratings: dict[str, int] = field(default_factory=dict)
    finished: bool = False

    @property
    def missing(self) -> list[str]:
        """The items still unanswered, in the protocol's order."""
        return [i for i in self.items if i not in self.ratings]


@dataclass(frozen=True)
class Tap:
    """Where and when one tap was made: the tablet's device id and the instant, server clock."""

    device_id: str
    made_at: datetime


@dataclass(frozen=True)
class SavedAnswer:
    """What one answer did: `new`, `changed`, `unchanged` (the same rating again, a new id),
    `older` (made before the tap that gave the stored rating: kept in the history only) or
    `repeat` (an id stored before: nothing done); `rating` is the item's stored rating and
    `ratings` every stored rating of the questionnaire, for a tablet to show."""

    item_id: str
    rating: int
    outcome: str
    answered: int
    asked: int
    ratings: dict[str, int] = field(default_factory=dict)


def tap_made_at(received: datetime, age_ms: int, link_opened: datetime) -> datetime:
    """The server-clock instant of a tap that reached the server at `received`, made `age_ms`
    before it was sent (measured on the tablet); one in the future or before its link was
    opened is refused."""
    if age_ms < 0:
        raise AnswerError(f"age_ms {age_ms} is negative: a tap cannot be made in the future")
    oldest_ms = (received - aware(link_opened)) / timedelta(milliseconds=1)
    if age_ms > oldest_ms:
        raise AnswerError(
            f"age_ms {age_ms} puts the tap before its tablet link was opened "
            f"({max(oldest_ms, 0):.0f} ms ago): it is not this link's"
        )
    return received - timedelta(milliseconds=age_ms)


def asked_items(protocol: Protocol, number: int) -> tuple[str, ...]:
    """The item ids asked after session `number`, in the protocol's order."""
    session = protocol.session(number)
    return tuple(i.id for i in protocol.questionnaire.items_for(session.questionnaire))


def questionnaire_state(
    session: Session, protocol: Protocol, study_id: str, code: str, number: int
) -> QuestionnaireState:
    """The stored answers of participant `code` after session `number`, and whether finished."""
    return _state(session, protocol, _participant_id(session, study_id, code), number)


# The tablet saves every tap through these statements: SQLAlchemy Core on the tables, built
# once (no ORM objects loaded or flushed, no statement built or cache key computed per tap).
_PERSON, _RESPONSE = Participant.__table__.c, QuestionnaireResponse.__table__.c
_TAP, _FINISH = AnswerTap.__table__.c, QuestionnaireFinish.__table__.c
_PERSON_ID = select(_PERSON.id).where(
    _PERSON.study_id == bindparam("study_id"), _PERSON.code == bindparam("code")
)
_RATINGS = select(_RESPONSE.item_id, _RESPONSE.rating).where(
    _RESPONSE.participant_id == bindparam("person"), _RESPONSE.session == bindparam("number")
)
_MADE_AT = select(func.coalesce(_RESPONSE.made_at, _RESPONSE.answered_at)).where(
    _RESPONSE.participant_id == bindparam("person"),
    _RESPONSE.session == bindparam("number"),
    _RESPONSE.item_id == bindparam("item"),
)
_DEVICES = (
    select(_TAP.device_id)
    .distinct()
    .where(_TAP.participant_id == bindparam("person"), _TAP.session == bindparam("number"))
)
_FINISHED = select(_FINISH.answers).where(
    _FINISH.participant_id == bindparam("person"), _FINISH.session == bindparam("number")
)
_KNOWN_TAP = select(_TAP.participant_id, _TAP.session, _TAP.item_id, _TAP.rating).where(
    _TAP.answer_id == bindparam("answer_id")
)
_ADD_RESPONSE = insert(QuestionnaireResponse.__table__)
_CHANGE_RESPONSE = (
    update(QuestionnaireResponse.__table__)
    .where(
        _RESPONSE.participant_id == bindparam("person"),
        _RESPONSE.session == bindparam("number"),
        _RESPONSE.item_id == bindparam("item"),
    )
    .values(rating=bindparam("new_rating"), answered_at=bindparam("now"), made_at=bindparam("made"))
)
_RETIME_RESPONSE = (
    update(QuestionnaireResponse.__table__)
    .where(
        _RESPONSE.participant_id == bindparam("person"),
        _RESPONSE.session == bindparam("number"),
        _RESPONSE.item_id == bindparam("item"),
    )
    .values(made_at=bindparam("made"))
)
_ADD_TAP = insert(AnswerTap.__table__)


def _participant_id(session: Session, study_id: str, code: str) -> int:
    """The id of participant `code` (exactly); an unknown code is refused as get_participant does."""
    person_id = session.scalar(_PERSON_ID, {"study_id": study_id, "code": code})
    return person_id if person_id is not None else get_participant(session, study_id, code).id


def _state(session: Session, protocol: Protocol, person_id: int, number: int) -> QuestionnaireState:
    session.flush()  # what this session added through the ORM is read back too
    where = {"person": person_id, "number": number}
    ratings = {item: rating for item, rating in session.execute(_RATINGS, where)}
    finished = session.scalar(_FINISHED, where) is not None
    return QuestionnaireState(number, asked_items(protocol, number), ratings, finished)


def check_answer(protocol: Protocol, number: int, item_id: str, rating: object) -> None:
    """Refuse an item not asked after session `number` or a rating outside the scale."""
    if item_id not in asked_items(protocol, number):
        raise AnswerError(f"item {item_id[:40]!r} is not asked after session {number}")
    if not isinstance(rating, int) or isinstance(rating, bool) or rating not in RATINGS:
        raise AnswerError(f"rating {rating!r} for item {item_id!r} must be an integer 1–5")


def save_answer(
    session: Session,
    protocol: Protocol,
    study_id: str,
    code: str,
    number: int,
    item_id: str,
    rating: int,
    answer_id: str | None,
    actor: str,
    tap: Tap | None = None,
) -> SavedAnswer:
    """Store one answer (in the caller's transaction); see the module's docstring.

    `tap` None means made now on no tablet (`PAGE_DEVICE`). `answer_id` None (the page
    without script, which sends whole pages) stores a tap only when the rating is new or
    changed, under an id made here, and a same rating after Finish is a harmless no-op there;
    a tablet's tap (an `answer_id`) after Finish is refused, so a finished link reads nothing.
    """
    check_answer(protocol, number, item_id, rating)
    if answer_id is not None and not ANSWER_ID.fullmatch(answer_id):
        raise AnswerError("answer_id must be 8–64 characters of A–Z a–z 0–9 _ -")
    person_id = _participant_id(session, study_id, code)
    state = _state(session, protocol, person_id, number)
    now = utcnow()  # after the flush in _state: rows the ORM added are older than this tap
    tap = tap or Tap(PAGE_DEVICE, now)
    if state.finished and answer_id is not None:
        raise AnswerConflict(
            f"the questionnaire after session {number} is finished: this link takes no more "
            "answers and shows none"
        )
    if answer_id is not None:
        known = session.execute(_KNOWN_TAP, {"answer_id": answer_id}).first()
        if known is not None:
            if tuple(known) != (person_id, number, item_id, rating):
                raise AnswerConflict(f"answer id {answer_id!r} was already used for another answer")
            return _saved(state, item_id, "repeat", state.ratings)
    before = state.ratings.get(item_id)
    where = {"person": person_id, "number": number, "item": item_id}
    stored_at = None if before is None else session.scalar(_MADE_AT, where)
    outcome = _outcome(before, rating, stored_at, tap.made_at)
    if outcome == "unchanged" and (answer_id is None or state.finished):
        return _saved(state, item_id, outcome, state.ratings)
    if state.finished:
        raise AnswerConflict(
            f"the questionnaire after session {number} is finished; answers are not changed"
        )
    if outcome == "new":
        session.execute(_ADD_RESPONSE, {"study_id": study_id, "participant_id": person_id,
                                        "session": number, "item_id": item_id, "rating": rating,
                                        "answered_at": now, "made_at": tap.made_at})  # fmt: skip
    elif outcome == "unchanged":
        session.execute(_RETIME_RESPONSE, {**where, "made": tap.made_at})
    elif outcome == "changed":
        session.execute(_CHANGE_RESPONSE, {**where, "new_rating": rating, "now": now,
                                           "made": tap.made_at})  # fmt: skip
        audit.record(session, "answer_changed", actor, study_id=study_id,
                     participant_id=person_id, session_number=number, item=item_id,
                     previous=before, rating=rating, device=tap.device_id)  # fmt: skip
    if answer_id is not None:
        _audit_a_joining_tablet(session, study_id, person_id, number, tap.device_id, actor)
    session.execute(_ADD_TAP, {"answer_id": answer_id or uuid.uuid4().hex, "study_id": study_id,
                               "participant_id": person_id, "session": number,
                               "item_id": item_id, "rating": rating, "previous_rating": before,
                               "tapped_at": now, "device_id": tap.device_id,
                               "made_at": tap.made_at, "outcome": outcome})  # fmt: skip
    ratings = state.ratings if outcome == "older" else {**state.ratings, item_id: rating}
    return _saved(state, item_id, outcome, ratings)


def _outcome(before: int | None, rating: int, stored_at: datetime | None, made_at: datetime) -> str:
    """What a tap does to the stored rating `before`, given when each was made: last tap wins."""
    if before is None:
        return "new"
    if stored_at is not None and made_at < aware(stored_at):
        return "older"
    return "unchanged" if before == rating else "changed"


def _saved(state: QuestionnaireState, item_id: str, outcome: str, ratings: dict[str, int]):
    return SavedAnswer(item_id, ratings[item_id], outcome, len(ratings), len(state.items), ratings)


def _audit_a_joining_tablet(
    session: Session, study_id: str, person_id: int, number: int, device_id: str, actor: str
) -> None:
    """The first tap of a device on a questionnaire another device has answered: a take-over,
    or a second tablet beside the first (both are allowed; docs/web.md), audited once."""
    devices = set(session.scalars(_DEVICES, {"person": person_id, "number": number}))
    if device_id in devices or not devices - {PAGE_DEVICE, "unrecorded"}:
        return
    audit.record(session, "tablet_joined", actor, study_id=study_id, participant_id=person_id,
                 session_number=number, device=device_id,
                 devices_before=sorted(devices))  # fmt: skip


def finish_questionnaire(
    session: Session, protocol: Protocol, study_id: str, code: str, number: int, actor: str
) -> bool:
    """Mark the questionnaire finished once every item is answered (True if this call did);
    finishing it again is a no-op, finishing it with items unanswered is refused naming them."""
    person = get_participant(session, study_id, code)
    state = _state(session, protocol, person.id, number)
    if state.finished:
        return False
    if state.missing:
        shown = ", ".join(state.missing[:5]) + (" …" if len(state.missing) > 5 else "")
        raise AnswerConflict(
            f"{len(state.missing)} of {len(state.items)} items are not answered yet ({shown})"
        )
    mark_finished(session, person, number, len(state.items))
    audit.record(session, "questionnaire_answered", actor, study_id=study_id,
                 participant_id=person.id, session_number=number,
                 answers=len(state.items))  # fmt: skip
    return True


def mark_finished(session: Session, person: Participant, number: int, answers: int) -> None:
    """Add the row that makes a complete questionnaire's answers final."""
    session.add(QuestionnaireFinish(participant_id=person.id, session=number,
                                    study_id=person.study_id, answers=answers))  # fmt: skip
    session.flush()

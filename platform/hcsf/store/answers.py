"""Questionnaire answers saved one tap at a time, changeable until the questionnaire is finished.

Each answer the tablet sends carries its own id (`answer_id`, made by the tablet): the first
time an id arrives its rating is stored, and every later arrival of the same id (a retry
after a dropped connection, a double send) is a no-op, whatever was tapped since, so a late
retry never undoes a newer tap. The ids are the primary key of `answer_tap`, which also keeps
every tap's rating and the one it replaced: a changed answer is audited there and in the
audit log. Once every item is answered the participant finishes the questionnaire
(`finish_questionnaire`): from then on its answers are final.
"""

from __future__ import annotations

import re
import uuid
from dataclasses import dataclass, field

from sqlalchemy import bindparam, insert, select, update
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol
from hcsf.store import audit
from hcsf.store.models import (
    AnswerTap,
    Participant,
    QuestionnaireFinish,
    QuestionnaireResponse,
    utcnow,
)
from hcsf.store.participants import get_participant

ANSWER_ID = re.compile(r"[A-Za-z0-9_-]{8,64}")
"""What a tablet's answer id looks like: a UUID, or any 8–64 URL-safe characters."""

RATINGS = range(1, 6)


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
class SavedAnswer:
    """What one answer did: `new`, `changed`, `unchanged` (the same rating again, a new id)
    or `repeat` (an id stored before: nothing done); `rating` is the item's stored rating."""

    item_id: str
    rating: int
    outcome: str
    answered: int
    asked: int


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
    .values(rating=bindparam("new_rating"), answered_at=bindparam("now"))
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
) -> SavedAnswer:
    """Store one answer (in the caller's transaction); see the module's docstring.

    `answer_id` None (the page without script, which sends whole pages) stores a tap only
    when the rating is new or changed, under an id made here.
    """
    check_answer(protocol, number, item_id, rating)
    if answer_id is not None and not ANSWER_ID.fullmatch(answer_id):
        raise AnswerError("answer_id must be 8–64 characters of A–Z a–z 0–9 _ -")
    person_id = _participant_id(session, study_id, code)
    state = _state(session, protocol, person_id, number)
    if answer_id is not None:
        known = session.execute(_KNOWN_TAP, {"answer_id": answer_id}).first()
        if known is not None:
            if tuple(known) != (person_id, number, item_id, rating):
                raise AnswerConflict(f"answer id {answer_id!r} was already used for another answer")
            current = state.ratings[item_id]
            return SavedAnswer(item_id, current, "repeat", len(state.ratings), len(state.items))
    before = state.ratings.get(item_id)
    outcome = "new" if before is None else "unchanged" if before == rating else "changed"
    if outcome == "unchanged" and (answer_id is None or state.finished):
        return SavedAnswer(item_id, rating, outcome, len(state.ratings), len(state.items))
    if state.finished:
        raise AnswerConflict(
            f"the questionnaire after session {number} is finished; answers are not changed"
        )
    now = utcnow()
    if outcome == "new":
        session.execute(_ADD_RESPONSE, {"study_id": study_id, "participant_id": person_id,
                                        "session": number, "item_id": item_id, "rating": rating,
                                        "answered_at": now})  # fmt: skip
    elif outcome == "changed":
        session.execute(_CHANGE_RESPONSE, {"person": person_id, "number": number, "item": item_id,
                                           "new_rating": rating, "now": now})  # fmt: skip
        audit.record(session, "answer_changed", actor, study_id=study_id,
                     participant_id=person_id, session_number=number, item=item_id,
                     previous=before, rating=rating)  # fmt: skip
    session.execute(_ADD_TAP, {"answer_id": answer_id or uuid.uuid4().hex, "study_id": study_id,
                               "participant_id": person_id, "session": number,
                               "item_id": item_id, "rating": rating, "previous_rating": before,
                               "tapped_at": now})  # fmt: skip
    answered = len(state.ratings) + (outcome == "new")
    return SavedAnswer(item_id, rating, outcome, answered, len(state.items))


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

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

from sqlalchemy import select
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
    person = get_participant(session, study_id, code)
    return _state(session, protocol, person, number)


def _state(
    session: Session, protocol: Protocol, person: Participant, number: int
) -> QuestionnaireState:
    rows = session.scalars(
        select(QuestionnaireResponse).where(
            QuestionnaireResponse.participant_id == person.id,
            QuestionnaireResponse.session == number,
        )
    )
    finished = session.get(QuestionnaireFinish, (person.id, number)) is not None
    return QuestionnaireState(
        number, asked_items(protocol, number), {r.item_id: r.rating for r in rows}, finished
    )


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
    person = get_participant(session, study_id, code)
    state = _state(session, protocol, person, number)
    if answer_id is not None:
        known = session.get(AnswerTap, answer_id)
        if known is not None:
            if (known.participant_id, known.session, known.item_id, known.rating) != (
                person.id, number, item_id, rating
            ):  # fmt: skip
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
        session.add(QuestionnaireResponse(study_id=study_id, participant_id=person.id,
                                          session=number, item_id=item_id, rating=rating,
                                          answered_at=now))  # fmt: skip
    elif outcome == "changed":
        row = session.scalar(
            select(QuestionnaireResponse).where(
                QuestionnaireResponse.participant_id == person.id,
                QuestionnaireResponse.session == number,
                QuestionnaireResponse.item_id == item_id,
            )
        )
        row.rating, row.answered_at = rating, now
        audit.record(session, "answer_changed", actor, study_id=study_id,
                     participant_id=person.id, session_number=number, item=item_id,
                     previous=before, rating=rating)  # fmt: skip
    session.add(AnswerTap(answer_id=answer_id or uuid.uuid4().hex, study_id=study_id,
                          participant_id=person.id, session=number, item_id=item_id,
                          rating=rating, previous_rating=before, tapped_at=now))  # fmt: skip
    session.flush()
    answered = len(state.ratings) + (outcome == "new")
    return SavedAnswer(item_id, rating, outcome, answered, len(state.items))


def finish_questionnaire(
    session: Session, protocol: Protocol, study_id: str, code: str, number: int, actor: str
) -> bool:
    """Mark the questionnaire finished once every item is answered (True if this call did);
    finishing it again is a no-op, finishing it with items unanswered is refused naming them."""
    person = get_participant(session, study_id, code)
    state = _state(session, protocol, person, number)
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

"""Storing session runs, their events and questionnaire answers.

A session can never be re-run: one run per (participant, session), and every start and
stop is an audit row. The study's rules (a group first, sessions in order, the condition
the protocol gives the group) are applied by :mod:`hcsf.study.schedule`, which calls
:func:`open_run`. Answers are idempotent: submitting the same rating twice is a no-op, a
different one is refused, never overwritten.
"""

from __future__ import annotations

from collections.abc import Iterable
from datetime import datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol
from hcsf.store import audit
from hcsf.store.base import DRIVEN_STATUSES, EVENT_KINDS, RUNNING, utcnow
from hcsf.store.models import Participant, Study
from hcsf.store.participants import get_participant
from hcsf.store.session_models import Event, QuestionnaireFinish, QuestionnaireResponse, SessionRun


class SessionError(HcsfError):
    """A session run, event or answer is refused."""


def driven_sessions(session: Session, participant_id: int) -> set[int]:
    """Numbers of the sessions a participant has finished (completed, aborted or interrupted)."""
    return set(
        session.scalars(
            select(SessionRun.session).where(
                SessionRun.participant_id == participant_id,
                SessionRun.status.in_(DRIVEN_STATUSES),
            )
        )
    )


def open_run(
    session: Session,
    study: Study,
    participant: Participant,
    number: int,
    condition: str,
    rig: str,
    actor: str,
) -> SessionRun:
    """Store a new running session with its condition and audit its start.

    Which session may start and under which condition is the study's rule
    (:func:`hcsf.study.schedule.start_session`); this stores it, and refuses a second run of
    the same (participant, session), since a session is never re-run.
    """
    existing = session.scalar(
        select(SessionRun).where(
            SessionRun.participant_id == participant.id, SessionRun.session == number
        )
    )
    if existing is not None:
        raise SessionError(
            f"session {number} of {participant.code!r} was already started ({existing.status}); a session is never re-run"
        )
    run = SessionRun(study_id=study.id, participant_id=participant.id, session=number,
                     condition=condition, rig=rig, status="running")  # fmt: skip
    session.add(run)
    session.flush()
    audit.record(session, "session_start", actor, study_id=study.id, participant_id=participant.id,
                 session_run_id=run.id, session_number=number, condition=condition, rig=rig)  # fmt: skip
    return run


def finish_session(
    session: Session,
    run_id: int,
    status: str,
    duration_s: float,
    actor: str,
    *,
    ended_at: datetime | None = None,
    reason: str = "",
) -> SessionRun:
    """Close a running session as completed, aborted or interrupted, with its driven time;
    ``reason`` (why it was aborted or interrupted) goes into the ``session_stop`` audit row."""
    if status not in DRIVEN_STATUSES:
        raise SessionError(f"status {status!r} is not one of {', '.join(DRIVEN_STATUSES)}")
    if not duration_s >= 0:
        raise SessionError(f"driven time {duration_s!r} must be a non-negative number of seconds")
    run = session.get(SessionRun, run_id)
    if run is None:
        raise SessionError(f"no session run {run_id}")
    if run.status != RUNNING:
        raise SessionError(f"session run {run_id} is already {run.status}")
    run.status, run.duration_s, run.ended_at = status, float(duration_s), ended_at or utcnow()
    why = {"reason": reason[:500]} if reason else {}
    audit.record(session, "session_stop", actor, study_id=run.study_id, participant_id=run.participant_id,
                 session_run_id=run.id, status=status, duration_s=float(duration_s), **why)  # fmt: skip
    return run


def record_events(
    session: Session, run_id: int, events: Iterable[tuple[float, str, float | None]]
) -> int:
    """Add (t, kind, value) events to a session run; an unknown kind is refused, naming it."""
    rows = []
    for t, kind, value in events:
        if kind not in EVENT_KINDS:
            raise SessionError(f"event kind {kind!r} is not one of {', '.join(EVENT_KINDS)}")
        rows.append(Event(session_run_id=run_id, t=float(t), kind=kind, value=value))
    session.add_all(rows)
    return len(rows)


def record_answers(
    session: Session,
    protocol: Protocol,
    study: Study,
    code: str,
    number: int,
    ratings: dict[str, int],
) -> int:
    """Store a questionnaire page's answers; returns how many were new.

    Items must belong to the questionnaire asked after session `number`, ratings
    must be 1–5. Re-sending an identical answer (a double submit, a reload) is a
    no-op; a different rating for an answered item is refused. A page that completes the
    questionnaire also finishes it (`hcsf.store.answers`: its answers are final).
    """
    asked = {i.id for i in protocol.questionnaire.items_for(protocol.session(number).questionnaire)}
    participant = get_participant(session, study.id, code)
    for item, rating in ratings.items():
        if item not in asked:
            raise SessionError(f"item {item!r} is not asked after session {number}")
        if not isinstance(rating, int) or isinstance(rating, bool) or not 1 <= rating <= 5:
            raise SessionError(f"rating {rating!r} for item {item!r} must be an integer 1–5")
    stored = {
        r.item_id: r.rating
        for r in session.scalars(
            select(QuestionnaireResponse).where(
                QuestionnaireResponse.participant_id == participant.id,
                QuestionnaireResponse.session == number,
            )
        )
    }
    new = 0
    for item, rating in ratings.items():
        if item in stored:
            if stored[item] != rating:
                raise SessionError(
                    f"item {item!r} of session {number} was already answered {stored[item]}; answers are not changed"
                )
            continue
        session.add(QuestionnaireResponse(study_id=study.id, participant_id=participant.id,
                                          session=number, item_id=item, rating=rating))  # fmt: skip
        new += 1
    session.flush()
    if (
        set(stored) | set(ratings) == asked
        and session.get(QuestionnaireFinish, (participant.id, number)) is None
    ):  # a whole page that completes the questionnaire finishes it
        session.add(QuestionnaireFinish(participant_id=participant.id, session=number,
                                        study_id=study.id, answers=len(asked)))  # fmt: skip
        session.flush()
    return new

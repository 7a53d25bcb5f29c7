"""The study's session rules: who may drive which session next, under which condition.

A participant drives only once assigned to a group, drives the protocol's sessions in
order (an earlier session must be finished: completed, aborted or interrupted), and drives
each under the condition the protocol gives their group for it. The store stores the run
(:func:`hcsf.store.sessions.open_run`), refusing a second run of the same session.
"""

from __future__ import annotations

from sqlalchemy.orm import Session

from hcsf.protocol import Protocol
from hcsf.store.models import Study
from hcsf.store.participants import current_arms, get_participant
from hcsf.store.session_models import SessionRun
from hcsf.store.sessions import SessionError, driven_sessions, open_run


class ScheduleError(SessionError):
    """A session the study's rules do not allow now: no group yet, or an earlier one not driven."""


def first_missing(protocol: Protocol, number: int, driven: set[int]) -> int | None:
    """The first session before `number` not yet driven, or None when every earlier one was."""
    return next(
        (s.number for s in protocol.sessions if s.number < number and s.number not in driven), None
    )


def condition_to_drive(
    protocol: Protocol, code: str, number: int, group: str | None, driven: set[int]
) -> str:
    """The condition participant `code` of `group` drives in session `number`, or ScheduleError.

    `driven` holds the numbers of the sessions they have finished.
    """
    protocol.session(number)
    if group is None:
        raise ScheduleError(
            f"participant {code!r} has no group yet; run `hcsf assign {code}` first"
        )
    missing = first_missing(protocol, number, driven)
    if missing is not None:
        raise ScheduleError(
            f"session {number} of {code!r} comes after session {missing}, not yet driven"
        )
    return protocol.condition_for(number, group)


def start_session(
    session: Session, protocol: Protocol, study: Study, code: str, number: int, rig: str, actor: str
) -> SessionRun:
    """Open session `number` of participant `code` with the condition their group gets."""
    protocol.session(number)
    participant = get_participant(session, study.id, code)
    group = current_arms(session, study.id).get(participant.id)
    driven = driven_sessions(session, participant.id)
    condition = condition_to_drive(protocol, code, number, group, driven)
    return open_run(session, study, participant, number, condition, rig, actor)

"""Registering and listing pseudonymous participants."""

from __future__ import annotations

import re
from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.store import audit
from hcsf.store.models import Assignment, Participant

CODE_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,39}$")
EMAIL_OR_NAME = re.compile(r"@|\s")


class ParticipantError(HcsfError):
    """A participant code or skill level is refused."""


@dataclass(frozen=True)
class ParticipantRow:
    code: str
    skill: int
    group: str | None
    registered_at: str


def check_code(code: str) -> str:
    """A pseudonymous code: 1–40 letters, digits, '-' or '_'; never an e-mail address or a name."""
    if EMAIL_OR_NAME.search(code):
        raise ParticipantError(
            f"participant code {code!r} looks like a name or e-mail address; use a pseudonymous code "
            "such as P001"
        )
    if not CODE_PATTERN.match(code):
        raise ParticipantError(
            f"participant code {code!r} is not valid: use 1–40 letters, digits, '-' or '_'"
        )
    return code


def check_skill(skill: int) -> int:
    if not 1 <= skill <= 5:
        raise ParticipantError(
            f"skill {skill} is out of range: the driving-experience scale is 1–5"
        )
    return skill


def add_participant(
    session: Session, study_id: str, code: str, skill: int, actor: str
) -> Participant:
    """Register a participant; a duplicate code in the study is refused."""
    check_code(code)
    check_skill(skill)
    if find_participant(session, study_id, code) is not None:
        raise ParticipantError(f"participant {code!r} is already registered in study {study_id!r}")
    participant = Participant(study_id=study_id, code=code, skill=skill)
    session.add(participant)
    session.flush()
    audit.record(
        session,
        "participant_added",
        actor,
        study_id=study_id,
        participant_id=participant.id,
        code=code,
        skill=skill,
    )
    return participant


def find_participant(session: Session, study_id: str, code: str) -> Participant | None:
    return session.scalar(
        select(Participant).where(Participant.study_id == study_id, Participant.code == code)
    )


def get_participant(session: Session, study_id: str, code: str) -> Participant:
    participant = find_participant(session, study_id, code)
    if participant is None:
        raise ParticipantError(f"no participant {code!r} in study {study_id!r}")
    return participant


def current_arms(session: Session, study_id: str) -> dict[int, str]:
    """Each assigned participant's arm: the arm of their latest assignment row."""
    latest = (
        select(Assignment.participant_id, func.max(Assignment.sequence).label("seq"))
        .where(Assignment.study_id == study_id)
        .group_by(Assignment.participant_id)
        .subquery()
    )
    rows = session.execute(
        select(Assignment.participant_id, Assignment.arm)
        .join(
            latest,
            (Assignment.participant_id == latest.c.participant_id)
            & (Assignment.sequence == latest.c.seq),
        )
        .where(Assignment.study_id == study_id)
    )
    return dict(rows.all())


def list_participants(session: Session, study_id: str) -> list[ParticipantRow]:
    """All participants of the study in registration order, with their current group."""
    arms = current_arms(session, study_id)
    people = session.scalars(
        select(Participant).where(Participant.study_id == study_id).order_by(Participant.id)
    )
    return [
        ParticipantRow(p.code, p.skill, arms.get(p.id), p.created_at.isoformat()) for p in people
    ]

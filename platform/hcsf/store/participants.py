"""Registering and listing pseudonymous participants."""

from __future__ import annotations

import re
from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.protocol import SkillScale
from hcsf.store import audit
from hcsf.store.models import Assignment, Participant, Study

CODE_MAX_LENGTH = 40
CODE_CHARS = re.compile(r"[A-Za-z0-9_-]")
CODE_PATTERN = re.compile(rf"[A-Za-z0-9][A-Za-z0-9_-]{{0,{CODE_MAX_LENGTH - 1}}}")
CODE_RULE = (
    f"a code is 1–{CODE_MAX_LENGTH} characters, each an ASCII letter A–Z or a–z, a digit 0–9, "
    "'-' or '_', and starts with a letter or digit"
)
EMAIL_OR_NAME = re.compile(r"@|\s")


class ParticipantError(HcsfError):
    """A participant code or skill level is refused."""


@dataclass(frozen=True)
class ParticipantRow:
    code: str
    skill: int
    group: str | None
    registered_at: str


def shown(code: str) -> str:
    """The code quoted for a message: at most 40 characters of it, and its length if longer."""
    if len(code) <= CODE_MAX_LENGTH:
        return repr(code)
    return f"{code[:CODE_MAX_LENGTH]!r}… ({len(code)} characters)"


def check_code(code: str) -> str:
    """A pseudonymous code (CODE_RULE, ASCII only); never an e-mail address or a name.

    ASCII only so that codes compare without case the same way everywhere: SQLite's
    lower(), which the unique index uses, folds only A–Z.
    """
    if EMAIL_OR_NAME.search(code):
        raise ParticipantError(
            f"participant code {shown(code)} looks like a name or e-mail address; use a "
            "pseudonymous code such as P001"
        )
    if CODE_PATTERN.fullmatch(code):
        return code
    if not code:
        problem = "it is empty"
    elif len(code) > CODE_MAX_LENGTH:
        problem = f"it is longer than {CODE_MAX_LENGTH} characters"
    elif code[0] in "-_":
        problem = f"it starts with {code[0]!r}"
    else:
        at, bad = next((i, ch) for i, ch in enumerate(code) if not CODE_CHARS.fullmatch(ch))
        kind = " (only the ASCII letters A–Z are accepted)" if bad.isalpha() else ""
        problem = f"character {at + 1}, {bad!r}, is not allowed{kind}"
    raise ParticipantError(f"participant code {shown(code)} is not valid: {problem}; {CODE_RULE}")


def check_skill(skill: int, scale: SkillScale) -> int:
    """``skill``, if it is a level of the protocol's driving-experience scale."""
    if skill not in scale.values:
        raise ParticipantError(
            f"skill {skill} is out of range: the driving-experience scale is {scale.span()}"
        )
    return skill


def study_skill_scale(session: Session, study_id: str) -> SkillScale:
    """The skill scale of the protocol study ``study_id`` is pinned to (its skill_scale.toml)."""
    pinned = session.scalar(select(Study.protocol).where(Study.id == study_id))  # any revision
    if pinned is None:
        raise ParticipantError(f"no study {study_id!r} in the database")
    return SkillScale.model_validate(pinned["skill_scale"])


def add_participant(
    session: Session, study_id: str, code: str, skill: int, actor: str
) -> Participant:
    """Register a participant; a duplicate code in the study is refused."""
    check_code(code)
    check_skill(skill, study_skill_scale(session, study_id))
    same = find_participant_any_case(session, study_id, code)
    if same is not None:
        known = (
            "" if same.code == code else f" as {same.code!r} (codes are unique regardless of case)"
        )
        raise ParticipantError(
            f"participant {code!r} is already registered in study {study_id!r}{known}"
        )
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


def find_participant_any_case(session: Session, study_id: str, code: str) -> Participant | None:
    """The participant whose code equals `code` ignoring ASCII case (at most one: unique index)."""
    return session.scalar(
        select(Participant).where(
            Participant.study_id == study_id, func.lower(Participant.code) == code.lower()
        )
    )


def get_participant(session: Session, study_id: str, code: str) -> Participant:
    """The participant with exactly this code; a code that differs only by case is suggested."""
    participant = find_participant(session, study_id, code)
    if participant is None:
        other = find_participant_any_case(session, study_id, code)
        hint = f"; did you mean {other.code!r}?" if other is not None else ""
        raise ParticipantError(f"no participant {shown(code)} in study {study_id!r}{hint}")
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

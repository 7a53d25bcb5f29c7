"""SQLAlchemy models of the study database.

The schema is changed only by Alembic revisions in migrations/ (at the top of the repository); the test suite
checks that these models and the migrated schema agree. Constraints live here
*and* in the schema: ranges as CHECKs, session numbers, conditions and items
as foreign keys into the protocol tables that a study's protocol fills in.

This module maps the study, its protocol tables, participants, assignments and the audit
log: what registering and assigning a participant touch. The tables of sessions, steps,
events, answers and the web app's accounts live in `hcsf.store.session_models` (import them
from there), so `hcsf participant add` and `hcsf assign` do not pay for mapping tables they
never touch (docs/benchmarks.md, "CLI start"). Both map on the declarative base of
`hcsf.store.base`. `all_models()` maps every table (for Alembic and the schema check).
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import (
    JSON,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    ForeignKeyConstraint,
    Index,
    Integer,
    String,
    Text,
    UniqueConstraint,
    func,
    text,
)
from sqlalchemy.orm import Mapped, mapped_column

from hcsf.protocol import SKILL_LEVELS
from hcsf.store.base import ASSIGNMENT_KINDS, Base, sql_in, utcnow

UNRECORDED_SOURCE = "unrecorded"
"""The protocol source of a study made before the study row kept one (an older schema)."""


class Study(Base):
    """One study: its id and the protocol it is pinned to (its JSON, sha256 and source)."""

    __tablename__ = "study"
    id: Mapped[str] = mapped_column(String(64), primary_key=True)
    title: Mapped[str] = mapped_column(Text, default="")
    protocol: Mapped[dict] = mapped_column(JSON)
    protocol_sha256: Mapped[str] = mapped_column(String(64))
    protocol_source: Mapped[str] = mapped_column(Text, server_default=UNRECORDED_SOURCE)
    """Where the pinned protocol came from: a folder's full path, or "packaged"."""
    allocation_seed: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class ProtocolSession(Base):
    """A session number the study's protocol defines (the target of session FKs)."""

    __tablename__ = "protocol_session"
    __table_args__ = (
        CheckConstraint("number >= 1", name="number_positive"),
        CheckConstraint("duration_s > 0", name="duration_positive"),
    )
    study_id: Mapped[str] = mapped_column(ForeignKey("study.id"), primary_key=True)
    number: Mapped[int] = mapped_column(Integer, primary_key=True)
    duration_s: Mapped[float] = mapped_column(Float)
    condition_rule: Mapped[str] = mapped_column(String(40))


class Condition(Base):
    """A condition code the study's protocol defines (the target of arm FKs)."""

    __tablename__ = "condition"
    __table_args__ = (
        CheckConstraint("lower(code) NOT IN ('none', 'na', 'nan', 'null', '')", name="not_na"),
    )
    study_id: Mapped[str] = mapped_column(ForeignKey("study.id"), primary_key=True)
    code: Mapped[str] = mapped_column(String(40), primary_key=True)
    label: Mapped[str] = mapped_column(String(80))
    filter: Mapped[str] = mapped_column(String(16))


class QuestionnaireItem(Base):
    """A questionnaire item the study's protocol defines (the target of response FKs)."""

    __tablename__ = "questionnaire_item"
    __table_args__ = (
        CheckConstraint(sql_in("polarity", ("affirmative", "negated")), name="polarity"),
    )
    study_id: Mapped[str] = mapped_column(ForeignKey("study.id"), primary_key=True)
    item_id: Mapped[str] = mapped_column(String(40), primary_key=True)
    metric: Mapped[str] = mapped_column(String(40))
    polarity: Mapped[str] = mapped_column(String(16))
    text: Mapped[str] = mapped_column(Text)


PARTICIPANT_CODE_NOCASE = "uq_participant_study_id_lower_code"


class Participant(Base):
    """A pseudonymous participant with a self-reported skill level; codes unique ignoring case."""

    __tablename__ = "participant"
    __table_args__ = (
        UniqueConstraint("study_id", "code"),
        UniqueConstraint("id", "study_id"),
        Index(PARTICIPANT_CODE_NOCASE, "study_id", func.lower(text("code")), unique=True),
        CheckConstraint(
            f"skill BETWEEN {SKILL_LEVELS[0]} AND {SKILL_LEVELS[-1]}", name="skill_range"
        ),
    )
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    study_id: Mapped[str] = mapped_column(ForeignKey("study.id"))
    code: Mapped[str] = mapped_column(String(40))
    skill: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Assignment(Base):
    """One allocation or override: append-only; a participant's arm is their latest row."""

    __tablename__ = "assignment"
    __table_args__ = (
        ForeignKeyConstraint(
            ["participant_id", "study_id"], ["participant.id", "participant.study_id"]
        ),
        ForeignKeyConstraint(["study_id", "arm"], ["condition.study_id", "condition.code"]),
        UniqueConstraint("study_id", "sequence"),
        CheckConstraint(sql_in("kind", ASSIGNMENT_KINDS), name="kind"),
        CheckConstraint("kind = 'allocation' OR reason IS NOT NULL", name="override_reason"),
        CheckConstraint(
            "probability IS NULL OR (probability >= 0 AND probability <= 1)",
            name="probability_range",
        ),
    )
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    study_id: Mapped[str] = mapped_column(String(64))
    participant_id: Mapped[int] = mapped_column(Integer)
    sequence: Mapped[int] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(16))
    arm: Mapped[str] = mapped_column(String(40))
    algorithm: Mapped[str] = mapped_column(String(40))
    algorithm_version: Mapped[str] = mapped_column(String(16))
    seed: Mapped[int | None] = mapped_column(Integer, nullable=True)
    covariate: Mapped[str | None] = mapped_column(String(40), nullable=True)
    covariate_value: Mapped[int | None] = mapped_column(Integer, nullable=True)
    imbalance: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    probability: Mapped[float | None] = mapped_column(Float, nullable=True)
    draw: Mapped[float | None] = mapped_column(Float, nullable=True)
    reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    operator: Mapped[str] = mapped_column(String(80))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class AuditLog(Base):
    """Append-only record of every assignment, override, session start/stop and export."""

    __tablename__ = "audit_log"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    actor: Mapped[str] = mapped_column(String(80))
    action: Mapped[str] = mapped_column(String(40), index=True)
    study_id: Mapped[str | None] = mapped_column(String(64), nullable=True)
    participant_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    detail: Mapped[dict] = mapped_column(JSON, default=dict)


def all_models() -> type[Base]:
    """`Base`, once every table is mapped on its metadata."""
    from hcsf.store import session_models  # noqa: F401  (maps its tables on Base.metadata)

    return Base

"""SQLAlchemy models of the study database.

The schema is changed only by Alembic revisions in hcsf/store/migrations/; the test suite
checks that these models and the migrated schema agree. Constraints live here
*and* in the schema: ranges as CHECKs, session numbers, conditions and items
as foreign keys into the protocol tables that a study's protocol fills in.
"""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import (
    JSON,
    Boolean,
    CheckConstraint,
    Column,
    DateTime,
    Float,
    ForeignKey,
    ForeignKeyConstraint,
    Index,
    Integer,
    MetaData,
    String,
    Table,
    Text,
    UniqueConstraint,
    func,
    text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from hcsf.store import step_columns

NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_N_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

SESSION_STATUSES = ("running", "completed", "aborted", "interrupted")
EVENT_KINDS = ("out_of_track", "collision", "reset", "lap")
ASSIGNMENT_KINDS = ("allocation", "override")
APPEND_ONLY_TABLES = ("assignment", "audit_log")


def utcnow() -> datetime:
    """Now, in UTC, timezone-aware."""
    return datetime.now(UTC)


def _in(column: str, values: tuple[str, ...]) -> str:
    return f"{column} IN ({', '.join(repr(v) for v in values)})"


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)


class Study(Base):
    """One study: its id and the protocol it was created with."""

    __tablename__ = "study"
    id: Mapped[str] = mapped_column(String(64), primary_key=True)
    title: Mapped[str] = mapped_column(Text, default="")
    protocol: Mapped[dict] = mapped_column(JSON)
    protocol_sha256: Mapped[str] = mapped_column(String(64))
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
        CheckConstraint(_in("polarity", ("affirmative", "negated")), name="polarity"),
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
        CheckConstraint("skill BETWEEN 1 AND 5", name="skill_range"),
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
        CheckConstraint(_in("kind", ASSIGNMENT_KINDS), name="kind"),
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


class SessionRun(Base):
    """One driven session of one participant; never re-run."""

    __tablename__ = "session_run"
    __table_args__ = (
        ForeignKeyConstraint(
            ["participant_id", "study_id"], ["participant.id", "participant.study_id"]
        ),
        ForeignKeyConstraint(
            ["study_id", "session"], ["protocol_session.study_id", "protocol_session.number"]
        ),
        ForeignKeyConstraint(["study_id", "condition"], ["condition.study_id", "condition.code"]),
        UniqueConstraint("participant_id", "session"),
        CheckConstraint(_in("status", SESSION_STATUSES), name="status"),
        CheckConstraint("duration_s IS NULL OR duration_s >= 0", name="duration"),
    )
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    study_id: Mapped[str] = mapped_column(String(64))
    participant_id: Mapped[int] = mapped_column(Integer)
    session: Mapped[int] = mapped_column(Integer)
    condition: Mapped[str] = mapped_column(String(40))
    status: Mapped[str] = mapped_column(String(16), default="running")
    rig: Mapped[str] = mapped_column(String(80), default="")
    started_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    ended_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    duration_s: Mapped[float | None] = mapped_column(Float, nullable=True)


_SQL_TYPES = {"int": Integer, "float": Float, "bool": Boolean, "str": Text}


def _step_table() -> Table:
    """The step table: its key (run, tick) and then every declared column, in order."""
    return Table(
        "step",
        Base.metadata,
        Column("session_run_id", ForeignKey("session_run.id"), primary_key=True),
        Column("step", Integer, primary_key=True, autoincrement=False),
        *(
            Column(c.name, _SQL_TYPES[c.type], nullable=c.nullable)
            for c in step_columns.STEP_COLUMNS
            if c.name != "step"
        ),
        sqlite_with_rowid=False,
    )


class Step(Base):
    """One 30 Hz control tick; its columns are declared in ``hcsf.store.step_columns``."""

    __table__ = _step_table()


class Event(Base):
    """Something that happened in a session: a failure, a reset, a completed lap."""

    __tablename__ = "event"
    __table_args__ = (CheckConstraint(_in("kind", EVENT_KINDS), name="kind"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    session_run_id: Mapped[int] = mapped_column(ForeignKey("session_run.id"), index=True)
    t: Mapped[float] = mapped_column(Float)
    kind: Mapped[str] = mapped_column(String(16))
    value: Mapped[float | None] = mapped_column(Float, nullable=True)


class QuestionnaireResponse(Base):
    """One answered item: one per (participant, session, item), rating 1–5 as given."""

    __tablename__ = "questionnaire_response"
    __table_args__ = (
        ForeignKeyConstraint(
            ["participant_id", "study_id"], ["participant.id", "participant.study_id"]
        ),
        ForeignKeyConstraint(
            ["study_id", "session"], ["protocol_session.study_id", "protocol_session.number"]
        ),
        ForeignKeyConstraint(
            ["study_id", "item_id"], ["questionnaire_item.study_id", "questionnaire_item.item_id"]
        ),
        UniqueConstraint("participant_id", "session", "item_id"),
        CheckConstraint("rating BETWEEN 1 AND 5", name="rating_range"),
    )
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    study_id: Mapped[str] = mapped_column(String(64))
    participant_id: Mapped[int] = mapped_column(Integer)
    session: Mapped[int] = mapped_column(Integer)
    item_id: Mapped[str] = mapped_column(String(40))
    rating: Mapped[int] = mapped_column(Integer)
    answered_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class AnswerTap(Base):
    """One answer as the tablet sent it, keyed by the tablet's own id for it: the history of
    every rating an item was given, and why a retried tap is stored once (the primary key)."""

    __tablename__ = "answer_tap"
    __table_args__ = (
        ForeignKeyConstraint(
            ["participant_id", "study_id"], ["participant.id", "participant.study_id"]
        ),
        ForeignKeyConstraint(
            ["study_id", "session"], ["protocol_session.study_id", "protocol_session.number"]
        ),
        ForeignKeyConstraint(
            ["study_id", "item_id"], ["questionnaire_item.study_id", "questionnaire_item.item_id"]
        ),
        CheckConstraint("rating BETWEEN 1 AND 5", name="rating_range"),
        Index("ix_answer_tap_participant_session", "participant_id", "session"),
    )
    answer_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    study_id: Mapped[str] = mapped_column(String(64))
    participant_id: Mapped[int] = mapped_column(Integer)
    session: Mapped[int] = mapped_column(Integer)
    item_id: Mapped[str] = mapped_column(String(40))
    rating: Mapped[int] = mapped_column(Integer)
    previous_rating: Mapped[int | None] = mapped_column(Integer, nullable=True)
    tapped_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class QuestionnaireFinish(Base):
    """A questionnaire the participant finished (every item answered): its answers are final."""

    __tablename__ = "questionnaire_finish"
    __table_args__ = (
        ForeignKeyConstraint(
            ["participant_id", "study_id"], ["participant.id", "participant.study_id"]
        ),
        ForeignKeyConstraint(
            ["study_id", "session"], ["protocol_session.study_id", "protocol_session.number"]
        ),
    )
    participant_id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session: Mapped[int] = mapped_column(Integer, primary_key=True)
    study_id: Mapped[str] = mapped_column(String(64))
    answers: Mapped[int] = mapped_column(Integer)
    finished_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Experimenter(Base):
    """An experimenter account (for the dashboard and the audit trail)."""

    # Unused today, kept on purpose: the web app (issue 14) turns this table into the
    # experimenter accounts (login, and the actor of audit rows). Its migration exists, so
    # removing it now would only mean adding it back.

    __tablename__ = "experimenter"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    username: Mapped[str] = mapped_column(String(80), unique=True)
    display_name: Mapped[str] = mapped_column(String(120), default="")
    password_hash: Mapped[str | None] = mapped_column(String(255), nullable=True)
    active: Mapped[bool] = mapped_column(Boolean, default=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class LoginSession(Base):
    """A dashboard login: the SHA-256 of its cookie token (the token itself is never stored),
    the CSRF token its forms carry, and when it expires or was logged out."""

    __tablename__ = "login_session"
    token_sha256: Mapped[str] = mapped_column(String(64), primary_key=True)
    experimenter_id: Mapped[int] = mapped_column(ForeignKey("experimenter.id"), index=True)
    csrf_token: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    ended_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class TabletToken(Base):
    """A tablet link for one participant's questionnaire after one session: the SHA-256 of
    its URL token, the CSRF token of its form, who opened it and when it expires."""

    __tablename__ = "tablet_token"
    __table_args__ = (
        ForeignKeyConstraint(
            ["participant_id", "study_id"], ["participant.id", "participant.study_id"]
        ),
        ForeignKeyConstraint(
            ["study_id", "session"], ["protocol_session.study_id", "protocol_session.number"]
        ),
    )
    token_sha256: Mapped[str] = mapped_column(String(64), primary_key=True)
    study_id: Mapped[str] = mapped_column(String(64))
    participant_id: Mapped[int] = mapped_column(Integer, index=True)
    session: Mapped[int] = mapped_column(Integer)
    csrf_token: Mapped[str] = mapped_column(String(64))
    created_by: Mapped[str] = mapped_column(String(80))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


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

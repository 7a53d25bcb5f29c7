"""SQLAlchemy models of what happens in sessions, and of the web app's accounts.

Session runs, their steps and events, questionnaire answers (with the tablet's taps and
finished questionnaires), experimenter accounts, login
sessions and tablet links: the tables `hcsf participant add` and `hcsf assign` never touch,
kept apart from `hcsf.store.models` so that those commands never map them (see its
docstring). Both modules map on `hcsf.store.base.Base`; neither imports the other.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import (
    Boolean,
    CheckConstraint,
    Column,
    DateTime,
    Float,
    ForeignKey,
    ForeignKeyConstraint,
    Index,
    Integer,
    String,
    Table,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column

from hcsf.store import step_columns
from hcsf.store.base import EVENT_KINDS, SESSION_STATUSES, Base, sql_in, utcnow


def _participant_session_keys() -> tuple[ForeignKeyConstraint, ForeignKeyConstraint]:
    """The composite keys of a row about one participant's session: the participant (within
    its study) and the protocol's session."""
    return (
        ForeignKeyConstraint(
            ["participant_id", "study_id"], ["participant.id", "participant.study_id"]
        ),
        ForeignKeyConstraint(
            ["study_id", "session"], ["protocol_session.study_id", "protocol_session.number"]
        ),
    )


def _item_key() -> ForeignKeyConstraint:
    """The composite key of a row about one questionnaire item of the study."""
    return ForeignKeyConstraint(
        ["study_id", "item_id"], ["questionnaire_item.study_id", "questionnaire_item.item_id"]
    )


class SessionRun(Base):
    """One driven session of one participant; never re-run."""

    __tablename__ = "session_run"
    __table_args__ = (
        *_participant_session_keys(),
        ForeignKeyConstraint(["study_id", "condition"], ["condition.study_id", "condition.code"]),
        UniqueConstraint("participant_id", "session"),
        CheckConstraint(sql_in("status", SESSION_STATUSES), name="status"),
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
    __table_args__ = (CheckConstraint(sql_in("kind", EVENT_KINDS), name="kind"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    session_run_id: Mapped[int] = mapped_column(ForeignKey("session_run.id"), index=True)
    t: Mapped[float] = mapped_column(Float)
    kind: Mapped[str] = mapped_column(String(16))
    value: Mapped[float | None] = mapped_column(Float, nullable=True)


class QuestionnaireResponse(Base):
    """One answered item: one per (participant, session, item), rating 1–5 as given."""

    __tablename__ = "questionnaire_response"
    __table_args__ = (
        *_participant_session_keys(),
        _item_key(),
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
    made_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    """When the tap that gave this rating was made (server clock); an older tap never replaces
    it. NULL only for rows the ORM adds without it (whole pages): then `answered_at` counts."""


class AnswerTap(Base):
    """One answer as the tablet sent it, keyed by the tablet's own id for it: the history of
    every rating an item was given, and why a retried tap is stored once (the primary key).
    `made_at` is when it was made (server clock), `tapped_at` when it reached the server;
    `outcome` says what it did (`older`: kept here, not applied: a newer tap was stored)."""

    __tablename__ = "answer_tap"
    __table_args__ = (
        *_participant_session_keys(),
        _item_key(),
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
    device_id: Mapped[str] = mapped_column(String(64), server_default="unrecorded")
    made_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    outcome: Mapped[str] = mapped_column(String(10), server_default="new")


class QuestionnaireFinish(Base):
    """A questionnaire the participant finished (every item answered): its answers are final."""

    __tablename__ = "questionnaire_finish"
    __table_args__ = (*_participant_session_keys(),)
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
    __table_args__ = (*_participant_session_keys(),)
    token_sha256: Mapped[str] = mapped_column(String(64), primary_key=True)
    study_id: Mapped[str] = mapped_column(String(64))
    participant_id: Mapped[int] = mapped_column(Integer, index=True)
    session: Mapped[int] = mapped_column(Integer)
    csrf_token: Mapped[str] = mapped_column(String(64))
    created_by: Mapped[str] = mapped_column(String(80))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))

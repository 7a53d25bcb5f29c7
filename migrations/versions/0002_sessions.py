"""Session runs, trajectory steps, events and questionnaire responses.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-12
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.create_table(
        "session_run",
        sa.Column("id", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("session", sa.Integer(), nullable=False),
        sa.Column("condition", sa.String(40), nullable=False),
        sa.Column("status", sa.String(16), nullable=False),
        sa.Column("rig", sa.String(80), nullable=False),
        sa.Column("started_at", TZ, nullable=False),
        sa.Column("ended_at", TZ, nullable=True),
        sa.Column("duration_s", sa.Float(), nullable=True),
        sa.CheckConstraint(
            "status IN ('running', 'completed', 'aborted', 'interrupted')",
            name="ck_session_run_status",
        ),
        sa.CheckConstraint("duration_s IS NULL OR duration_s >= 0", name="ck_session_run_duration"),
        sa.ForeignKeyConstraint(
            ["participant_id", "study_id"],
            ["participant.id", "participant.study_id"],
            name="fk_session_run_participant_id_study_id_participant",
        ),
        sa.ForeignKeyConstraint(
            ["study_id", "session"],
            ["protocol_session.study_id", "protocol_session.number"],
            name="fk_session_run_study_id_session_protocol_session",
        ),
        sa.ForeignKeyConstraint(
            ["study_id", "condition"],
            ["condition.study_id", "condition.code"],
            name="fk_session_run_study_id_condition_condition",
        ),
        sa.PrimaryKeyConstraint("id", name="pk_session_run"),
        sa.UniqueConstraint(
            "participant_id", "session", name="uq_session_run_participant_id_session"
        ),
    )
    op.create_table(
        "step",
        sa.Column("session_run_id", sa.Integer(), nullable=False),
        sa.Column("step", sa.Integer(), autoincrement=False, nullable=False),
        *(
            sa.Column(name, sa.Float(), nullable=False)
            for name in (
                "t",
                "human_steer",
                "human_throttle",
                "human_brake",
                "steer",
                "throttle",
                "brake",
            )
        ),
        sa.Column("intervened", sa.Boolean(), nullable=False),
        *(
            sa.Column(name, sa.Float(), nullable=True)
            for name in ("q_human", "v", "lam", "latency_ms")
        ),
        *(
            sa.Column(name, sa.Float(), nullable=False)
            for name in ("margin", "x", "y", "z", "speed")
        ),
        sa.Column("opponent_distance", sa.Float(), nullable=True),
        sa.Column("lap", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["session_run_id"], ["session_run.id"], name="fk_step_session_run_id_session_run"
        ),
        sa.PrimaryKeyConstraint("session_run_id", "step", name="pk_step"),
        sqlite_with_rowid=False,
    )
    op.create_table(
        "event",
        sa.Column("id", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("session_run_id", sa.Integer(), nullable=False),
        sa.Column("t", sa.Float(), nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("value", sa.Float(), nullable=True),
        sa.CheckConstraint(
            "kind IN ('out_of_track', 'collision', 'reset', 'lap')", name="ck_event_kind"
        ),
        sa.ForeignKeyConstraint(
            ["session_run_id"], ["session_run.id"], name="fk_event_session_run_id_session_run"
        ),
        sa.PrimaryKeyConstraint("id", name="pk_event"),
    )
    op.create_index("ix_event_session_run_id", "event", ["session_run_id"])
    op.create_table(
        "questionnaire_response",
        sa.Column("id", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("session", sa.Integer(), nullable=False),
        sa.Column("item_id", sa.String(40), nullable=False),
        sa.Column("rating", sa.Integer(), nullable=False),
        sa.Column("answered_at", TZ, nullable=False),
        sa.CheckConstraint("rating BETWEEN 1 AND 5", name="ck_questionnaire_response_rating_range"),
        sa.ForeignKeyConstraint(
            ["participant_id", "study_id"],
            ["participant.id", "participant.study_id"],
            name="fk_questionnaire_response_participant_id_study_id_participant",
        ),
        sa.ForeignKeyConstraint(
            ["study_id", "session"],
            ["protocol_session.study_id", "protocol_session.number"],
            name="fk_questionnaire_response_study_id_session_protocol_session",
        ),
        sa.ForeignKeyConstraint(
            ["study_id", "item_id"],
            ["questionnaire_item.study_id", "questionnaire_item.item_id"],
            name="fk_questionnaire_response_study_id_item_id_questionnaire_item",
        ),
        sa.PrimaryKeyConstraint("id", name="pk_questionnaire_response"),
        sa.UniqueConstraint(
            "participant_id",
            "session",
            "item_id",
            name="uq_questionnaire_response_participant_id_session_item_id",
        ),
    )


def downgrade() -> None:
    op.drop_table("questionnaire_response")
    op.drop_index("ix_event_session_run_id", table_name="event")
    op.drop_table("event")
    op.drop_table("step")
    op.drop_table("session_run")

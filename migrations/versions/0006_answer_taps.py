"""Answers saved tap by tap: each tap's own id, and the questionnaires finished.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-16

`answer_tap` holds one row per answer the tablet sent, keyed by the id the tablet gave it,
so a retried tap is stored once; its rows are the history of an item's ratings (a changed
answer keeps its previous rating). `questionnaire_finish` marks a questionnaire whose
every item was answered and that the participant finished: its answers are final.
Both are new tables, so the upgrade touches no existing row.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.create_table(
        "answer_tap",
        sa.Column("answer_id", sa.String(64), nullable=False),
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("session", sa.Integer(), nullable=False),
        sa.Column("item_id", sa.String(40), nullable=False),
        sa.Column("rating", sa.Integer(), nullable=False),
        sa.Column("previous_rating", sa.Integer(), nullable=True),
        sa.Column("tapped_at", TZ, nullable=False),
        sa.CheckConstraint("rating BETWEEN 1 AND 5", name="ck_answer_tap_rating_range"),
        sa.ForeignKeyConstraint(
            ["participant_id", "study_id"],
            ["participant.id", "participant.study_id"],
            name="fk_answer_tap_participant_id_study_id_participant",
        ),
        sa.ForeignKeyConstraint(
            ["study_id", "session"],
            ["protocol_session.study_id", "protocol_session.number"],
            name="fk_answer_tap_study_id_session_protocol_session",
        ),
        sa.ForeignKeyConstraint(
            ["study_id", "item_id"],
            ["questionnaire_item.study_id", "questionnaire_item.item_id"],
            name="fk_answer_tap_study_id_item_id_questionnaire_item",
        ),
        sa.PrimaryKeyConstraint("answer_id", name="pk_answer_tap"),
    )
    op.create_index(
        "ix_answer_tap_participant_session", "answer_tap", ["participant_id", "session"]
    )
    op.create_table(
        "questionnaire_finish",
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("session", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("answers", sa.Integer(), nullable=False),
        sa.Column("finished_at", TZ, nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id", "study_id"],
            ["participant.id", "participant.study_id"],
            name="fk_questionnaire_finish_participant_id_study_id_participant",
        ),
        sa.ForeignKeyConstraint(
            ["study_id", "session"],
            ["protocol_session.study_id", "protocol_session.number"],
            name="fk_questionnaire_finish_study_id_session_protocol_session",
        ),
        sa.PrimaryKeyConstraint("participant_id", "session", name="pk_questionnaire_finish"),
    )


def downgrade() -> None:
    op.drop_table("questionnaire_finish")
    op.drop_index("ix_answer_tap_participant_session", table_name="answer_tap")
    op.drop_table("answer_tap")

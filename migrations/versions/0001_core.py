"""Core tables: study and its protocol, participants, assignments, experimenters, audit log.

Revision ID: 0001
Revises:
Create Date: 2026-12-12
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)
APPEND_ONLY = ("assignment", "audit_log")


def upgrade() -> None:
    op.create_table(
        "study",
        sa.Column("id", sa.String(64), nullable=False),
        sa.Column("title", sa.Text(), nullable=False),
        sa.Column("protocol", sa.JSON(), nullable=False),
        sa.Column("protocol_sha256", sa.String(64), nullable=False),
        sa.Column("allocation_seed", sa.Integer(), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_study"),
    )
    op.create_table(
        "protocol_session",
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("duration_s", sa.Float(), nullable=False),
        sa.Column("condition_rule", sa.String(40), nullable=False),
        sa.CheckConstraint("number >= 1", name="ck_protocol_session_number_positive"),
        sa.CheckConstraint("duration_s > 0", name="ck_protocol_session_duration_positive"),
        sa.ForeignKeyConstraint(
            ["study_id"], ["study.id"], name="fk_protocol_session_study_id_study"
        ),
        sa.PrimaryKeyConstraint("study_id", "number", name="pk_protocol_session"),
    )
    op.create_table(
        "condition",
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("code", sa.String(40), nullable=False),
        sa.Column("label", sa.String(80), nullable=False),
        sa.Column("filter", sa.String(16), nullable=False),
        sa.CheckConstraint(
            "lower(code) NOT IN ('none', 'na', 'nan', 'null', '')", name="ck_condition_not_na"
        ),
        sa.ForeignKeyConstraint(["study_id"], ["study.id"], name="fk_condition_study_id_study"),
        sa.PrimaryKeyConstraint("study_id", "code", name="pk_condition"),
    )
    op.create_table(
        "questionnaire_item",
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("item_id", sa.String(40), nullable=False),
        sa.Column("metric", sa.String(40), nullable=False),
        sa.Column("polarity", sa.String(16), nullable=False),
        sa.Column("text", sa.Text(), nullable=False),
        sa.CheckConstraint(
            "polarity IN ('affirmative', 'negated')", name="ck_questionnaire_item_polarity"
        ),
        sa.ForeignKeyConstraint(
            ["study_id"], ["study.id"], name="fk_questionnaire_item_study_id_study"
        ),
        sa.PrimaryKeyConstraint("study_id", "item_id", name="pk_questionnaire_item"),
    )
    op.create_table(
        "participant",
        sa.Column("id", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("code", sa.String(40), nullable=False),
        sa.Column("skill", sa.Integer(), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.CheckConstraint("skill BETWEEN 1 AND 5", name="ck_participant_skill_range"),
        sa.ForeignKeyConstraint(["study_id"], ["study.id"], name="fk_participant_study_id_study"),
        sa.PrimaryKeyConstraint("id", name="pk_participant"),
        sa.UniqueConstraint("study_id", "code", name="uq_participant_study_id_code"),
        sa.UniqueConstraint("id", "study_id", name="uq_participant_id_study_id"),
    )
    op.create_table(
        "assignment",
        sa.Column("id", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("sequence", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("arm", sa.String(40), nullable=False),
        sa.Column("algorithm", sa.String(40), nullable=False),
        sa.Column("algorithm_version", sa.String(16), nullable=False),
        sa.Column("seed", sa.Integer(), nullable=True),
        sa.Column("covariate", sa.String(40), nullable=True),
        sa.Column("covariate_value", sa.Integer(), nullable=True),
        sa.Column("imbalance", sa.JSON(), nullable=True),
        sa.Column("probability", sa.Float(), nullable=True),
        sa.Column("draw", sa.Float(), nullable=True),
        sa.Column("reason", sa.Text(), nullable=True),
        sa.Column("operator", sa.String(80), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.CheckConstraint("kind IN ('allocation', 'override')", name="ck_assignment_kind"),
        sa.CheckConstraint(
            "kind = 'allocation' OR reason IS NOT NULL", name="ck_assignment_override_reason"
        ),
        sa.CheckConstraint(
            "probability IS NULL OR (probability >= 0 AND probability <= 1)",
            name="ck_assignment_probability_range",
        ),
        sa.ForeignKeyConstraint(
            ["participant_id", "study_id"],
            ["participant.id", "participant.study_id"],
            name="fk_assignment_participant_id_study_id_participant",
        ),
        sa.ForeignKeyConstraint(
            ["study_id", "arm"],
            ["condition.study_id", "condition.code"],
            name="fk_assignment_study_id_arm_condition",
        ),
        sa.PrimaryKeyConstraint("id", name="pk_assignment"),
        sa.UniqueConstraint("study_id", "sequence", name="uq_assignment_study_id_sequence"),
    )
    op.create_table(
        "experimenter",
        sa.Column("id", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("username", sa.String(80), nullable=False),
        sa.Column("display_name", sa.String(120), nullable=False),
        sa.Column("password_hash", sa.String(255), nullable=True),
        sa.Column("active", sa.Boolean(), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_experimenter"),
        sa.UniqueConstraint("username", name="uq_experimenter_username"),
    )
    op.create_table(
        "audit_log",
        sa.Column("id", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("at", TZ, nullable=False),
        sa.Column("actor", sa.String(80), nullable=False),
        sa.Column("action", sa.String(40), nullable=False),
        sa.Column("study_id", sa.String(64), nullable=True),
        sa.Column("participant_id", sa.Integer(), nullable=True),
        sa.Column("detail", sa.JSON(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_audit_log"),
    )
    op.create_index("ix_audit_log_action", "audit_log", ["action"])
    _create_append_only_triggers()


def downgrade() -> None:
    _drop_append_only_triggers()
    op.drop_index("ix_audit_log_action", table_name="audit_log")
    for table in (
        "audit_log",
        "experimenter",
        "assignment",
        "participant",
        "questionnaire_item",
        "condition",
        "protocol_session",
        "study",
    ):
        op.drop_table(table)


def _create_append_only_triggers() -> None:
    """Rows of the append-only tables can be inserted, never updated or deleted."""
    if op.get_bind().dialect.name == "postgresql":
        op.execute(
            "CREATE FUNCTION hcsf_append_only() RETURNS trigger AS $$ BEGIN "
            "RAISE EXCEPTION '% is append-only', TG_TABLE_NAME; END $$ LANGUAGE plpgsql"
        )
        for table in APPEND_ONLY:
            op.execute(
                f"CREATE TRIGGER {table}_append_only BEFORE UPDATE OR DELETE ON {table} "
                "FOR EACH ROW EXECUTE FUNCTION hcsf_append_only()"
            )
        return
    for table in APPEND_ONLY:
        for verb in ("UPDATE", "DELETE"):
            op.execute(
                f"CREATE TRIGGER {table}_no_{verb.lower()} BEFORE {verb} ON {table} "
                f"BEGIN SELECT RAISE(ABORT, '{table} is append-only'); END"
            )


def _drop_append_only_triggers() -> None:
    if op.get_bind().dialect.name == "postgresql":
        for table in APPEND_ONLY:
            op.execute(f"DROP TRIGGER {table}_append_only ON {table}")
        op.execute("DROP FUNCTION hcsf_append_only()")
        return
    for table in APPEND_ONLY:
        for verb in ("update", "delete"):
            op.execute(f"DROP TRIGGER {table}_no_{verb}")

"""The web app's server-side logins and tablet links.

Revision ID: 0005
Revises: 0004 (on main: rechain after 0005)
Create Date: 2026-12-16

`login_session` holds one row per dashboard login, keyed by the SHA-256 of the cookie's
token (a stolen database gives no usable cookie), with the CSRF token of its forms.
`tablet_token` holds one row per tablet link: one participant, one session's questionnaire.
Both are new tables, so the upgrade touches no existing row.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.create_table(
        "login_session",
        sa.Column("token_sha256", sa.String(64), nullable=False),
        sa.Column("experimenter_id", sa.Integer(), nullable=False),
        sa.Column("csrf_token", sa.String(64), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.Column("expires_at", TZ, nullable=False),
        sa.Column("ended_at", TZ, nullable=True),
        sa.ForeignKeyConstraint(
            ["experimenter_id"],
            ["experimenter.id"],
            name="fk_login_session_experimenter_id_experimenter",
        ),
        sa.PrimaryKeyConstraint("token_sha256", name="pk_login_session"),
    )
    op.create_index("ix_login_session_experimenter_id", "login_session", ["experimenter_id"])
    op.create_table(
        "tablet_token",
        sa.Column("token_sha256", sa.String(64), nullable=False),
        sa.Column("study_id", sa.String(64), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("session", sa.Integer(), nullable=False),
        sa.Column("csrf_token", sa.String(64), nullable=False),
        sa.Column("created_by", sa.String(80), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.Column("expires_at", TZ, nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id", "study_id"],
            ["participant.id", "participant.study_id"],
            name="fk_tablet_token_participant_id_study_id_participant",
        ),
        sa.ForeignKeyConstraint(
            ["study_id", "session"],
            ["protocol_session.study_id", "protocol_session.number"],
            name="fk_tablet_token_study_id_session_protocol_session",
        ),
        sa.PrimaryKeyConstraint("token_sha256", name="pk_tablet_token"),
    )
    op.create_index("ix_tablet_token_participant_id", "tablet_token", ["participant_id"])


def downgrade() -> None:
    op.drop_index("ix_tablet_token_participant_id", table_name="tablet_token")
    op.drop_table("tablet_token")
    op.drop_index("ix_login_session_experimenter_id", table_name="login_session")
    op.drop_table("login_session")

"""Where a study's pinned protocol came from: `study.protocol_source`.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-22

The study row already keeps its protocol (JSON) and that protocol's sha256; this adds the
folder it was read from (its full path, or "packaged" for the protocol shipped in the
package), which the refusal of a different protocol names. Studies made before this revision
keep every row and read "unrecorded". SQLite adds and drops the column in place.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column(
        "study",
        sa.Column("protocol_source", sa.Text(), nullable=False, server_default="unrecorded"),
    )


def downgrade() -> None:
    op.drop_column("study", "protocol_source")

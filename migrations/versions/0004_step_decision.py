"""The whole filter decision in each step: candidate index, constraint met, fault.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-16

The three columns are nullable, so steps recorded before this revision are kept as they
are, with NULL (unknown) in the new columns. SQLite adds and drops them in place
(ALTER TABLE … ADD/DROP COLUMN, SQLite ≥ 3.35), without rebuilding the step table.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

COLUMNS = (
    ("candidate_index", sa.Integer()),
    ("constraint_met", sa.Boolean()),
    ("fault", sa.Text()),
)


def upgrade() -> None:
    for name, type_ in COLUMNS:
        op.add_column("step", sa.Column(name, type_, nullable=True))


def downgrade() -> None:
    for name, _ in reversed(COLUMNS):
        op.drop_column("step", name)

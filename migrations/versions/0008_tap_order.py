"""Taps ordered by when they were made: each tap's device, its instant and what it did.

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-22

Two tablets on one link may deliver their taps out of order (one was offline), so a tap is
ordered by when it was made, not when it arrived (docs/web.md, "Two tablets on one link").
`answer_tap` gains `device_id` (the tablet that sent it), `made_at` (when it was made, on the
server's clock) and `outcome` (new, changed, unchanged, or older: kept in the history but
not applied, a newer tap was stored); `questionnaire_response` gains `made_at`, the instant of
the tap that gave the stored rating, which a later tap must not be older than.

Every existing row is kept: its taps get device `unrecorded`, `made_at` = the time they
reached the server (`tapped_at`; before this revision that was the only order) and the
outcome their ratings show; a stored answer's `made_at` is its `answered_at`. Downgrading
drops the four columns (in place on SQLite ≥ 3.35) and keeps every row.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0008"
down_revision = "0007"
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.add_column(
        "answer_tap",
        sa.Column("device_id", sa.String(64), nullable=False, server_default="unrecorded"),
    )
    op.add_column("answer_tap", sa.Column("made_at", TZ, nullable=True))
    op.add_column(
        "answer_tap", sa.Column("outcome", sa.String(10), nullable=False, server_default="new")
    )
    op.add_column("questionnaire_response", sa.Column("made_at", TZ, nullable=True))
    op.execute("UPDATE answer_tap SET made_at = tapped_at")
    op.execute(
        "UPDATE answer_tap SET outcome = CASE WHEN previous_rating IS NULL THEN 'new' "
        "WHEN previous_rating = rating THEN 'unchanged' ELSE 'changed' END"
    )
    op.execute("UPDATE questionnaire_response SET made_at = answered_at")


def downgrade() -> None:
    op.drop_column("questionnaire_response", "made_at")
    for name in ("outcome", "made_at", "device_id"):
        op.drop_column("answer_tap", name)

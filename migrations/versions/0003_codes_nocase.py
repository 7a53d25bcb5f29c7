"""Participant codes unique regardless of case: a unique index on (study_id, lower(code)).

Refused, changing nothing, on a database where one study holds two codes that differ only
by case (P001 and p001): it lists them, for the lab to decide which participant is which.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-16
"""

from __future__ import annotations

from collections import defaultdict

import sqlalchemy as sa
from alembic import op

from hcsf.store.db import DatabaseError

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

INDEX = "uq_participant_study_id_lower_code"


def _codes_differing_only_by_case() -> list[tuple[str, list[str]]]:
    """(study, codes) for every group of codes that lower() makes equal."""
    rows = op.get_bind().execute(
        sa.text("SELECT study_id, code, lower(code) FROM participant ORDER BY study_id, code")
    )
    groups: dict[tuple[str, str], list[str]] = defaultdict(list)
    for study_id, code, folded in rows:
        groups[(study_id, folded)].append(code)
    return [(study, codes) for (study, _), codes in groups.items() if len(codes) > 1]


def upgrade() -> None:
    clashes = _codes_differing_only_by_case()
    if clashes:
        listed = "; ".join(f"study {s!r}: {', '.join(codes)}" for s, codes in clashes)
        raise DatabaseError(
            "cannot make participant codes unique regardless of case (revision 0003): these "
            f"codes differ only by case: {listed}. Nothing was changed; rename all but one of "
            "each group (e.g. with sqlite3 or psql: UPDATE participant SET code = ...) and rerun "
            "`hcsf db upgrade`"
        )
    op.create_index(INDEX, "participant", ["study_id", sa.text("lower(code)")], unique=True)


def downgrade() -> None:
    op.drop_index(INDEX, table_name="participant")

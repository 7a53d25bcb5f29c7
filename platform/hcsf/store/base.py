"""The declarative base every model maps on, and the store's enums: what both model modules
(`hcsf.store.models`, `hcsf.store.session_models`) import, so neither imports the other.

`is_driven` is the one definition of a driven session: its run exists and has ended
(completed, aborted or interrupted); the questionnaire after it is due from then on.
"""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import MetaData
from sqlalchemy.orm import DeclarativeBase

NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_N_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

RUNNING = "running"
SESSION_STATUSES = (RUNNING, "completed", "aborted", "interrupted")
DRIVEN_STATUSES = tuple(s for s in SESSION_STATUSES if s != RUNNING)
"""The statuses of a run that has ended: its session has been driven."""
EVENT_KINDS = ("out_of_track", "collision", "reset", "lap")
ASSIGNMENT_KINDS = ("allocation", "override")
APPEND_ONLY_TABLES = ("assignment", "audit_log")


def is_driven(status: str | None) -> bool:
    """Whether a session whose run has this status (None: no run yet) has been driven."""
    return status in DRIVEN_STATUSES


def utcnow() -> datetime:
    """Now, in UTC, timezone-aware."""
    return datetime.now(UTC)


def sql_in(column: str, values: tuple[str, ...]) -> str:
    """A CHECK constraint's SQL: ``column`` holds one of ``values``."""
    return f"{column} IN ({', '.join(repr(v) for v in values)})"


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)

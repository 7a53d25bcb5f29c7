"""Append-only audit rows: who did what, when, to which study and participant."""

from __future__ import annotations

from sqlalchemy.orm import Session

from hcsf.store.models import AuditLog


def record(
    session: Session,
    action: str,
    actor: str,
    *,
    study_id: str | None = None,
    participant_id: int | None = None,
    **detail: object,
) -> AuditLog:
    """Add one audit row in the caller's transaction (so it commits or rolls back with the change)."""
    row = AuditLog(
        action=action, actor=actor, study_id=study_id, participant_id=participant_id, detail=detail
    )
    session.add(row)
    return row

"""The session runs of a study as a list: who drove which session, how, for how long, how it ended."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from hcsf.store.models import Participant
from hcsf.store.session_models import SessionRun, Step


@dataclass(frozen=True)
class RunRow:
    """One session run with its recorded step count."""

    id: int
    code: str
    session: int
    condition: str
    status: str
    rig: str
    steps: int
    duration_s: float | None
    started_at: datetime


def list_runs(session: Session, study_id: str) -> list[RunRow]:
    """Every run of the study, oldest first, with how many steps it recorded."""
    steps = (
        select(Step.session_run_id, func.count().label("n"))
        .group_by(Step.session_run_id)
        .subquery()
    )
    rows = session.execute(
        select(SessionRun, Participant.code, func.coalesce(steps.c.n, 0))
        .join(Participant, Participant.id == SessionRun.participant_id)
        .outerjoin(steps, steps.c.session_run_id == SessionRun.id)
        .where(SessionRun.study_id == study_id)
        .order_by(SessionRun.id)
    ).all()
    return [
        RunRow(
            r.id, code, r.session, r.condition, r.status, r.rig, int(n), r.duration_s, r.started_at
        )
        for r, code, n in rows
    ]

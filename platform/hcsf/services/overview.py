"""What the dashboard, the API and ``hcsf audit log`` read: the study at a glance and the newest
audit rows, each written once.

Example::

    overview = study_overview(engine, protocol)
    overview.participants, overview.groups, overview.runs   # 12, {"hcsf": 4, ...}, {"completed": 30}
    [row.action for row in audit_page(engine, 3)]            # the newest three, newest first
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import Engine, func, select

from hcsf.protocol import Protocol
from hcsf.store.db import read_only
from hcsf.store.models import AuditLog, Study
from hcsf.store.participants import list_participants
from hcsf.store.session_models import QuestionnaireResponse, SessionRun


@dataclass(frozen=True)
class StudyOverview:
    """The study row (None before the first registration), its participants, how many are in
    each group (every condition of the protocol named, zero or not), its session runs by
    status and its stored answers."""

    study: Study | None
    participants: int
    groups: dict[str, int]
    runs: dict[str, int]
    answers: int


def study_overview(engine: Engine, protocol: Protocol) -> StudyOverview:
    """The study at a glance: participants per group, session runs by status, answers stored."""
    sid = protocol.study.id
    with read_only(engine) as s:
        study = s.get(Study, sid)
        people = list_participants(s, sid)
        runs = dict(s.execute(select(SessionRun.status, func.count())
                              .where(SessionRun.study_id == sid)
                              .group_by(SessionRun.status)).all())  # fmt: skip
        answers = s.scalar(select(func.count()).where(QuestionnaireResponse.study_id == sid))
    groups = {c.code: 0 for c in protocol.conditions}
    for p in people:
        if p.group is not None:
            groups[p.group] = groups.get(p.group, 0) + 1
    return StudyOverview(study=study, participants=len(people), groups=groups, runs=runs,
                         answers=answers or 0)  # fmt: skip


def audit_page(engine: Engine, limit: int) -> list[AuditLog]:
    """The newest ``limit`` audit rows, newest first."""
    with read_only(engine) as s:
        return list(s.scalars(select(AuditLog).order_by(AuditLog.id.desc()).limit(limit)).all())

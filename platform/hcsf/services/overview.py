"""What the dashboard, the API and ``hcsf audit log`` read: the study at a glance and the newest
audit rows, each written once.

Example::

    overview = study_overview(engine, protocol)
    overview.participants, overview.groups, overview.runs   # 12, {"hcsf": 4, ...}, {"completed": 30}
    [row.action for row in audit_page(engine, 3)]            # the newest three, newest first
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, date, datetime, time, timedelta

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


@dataclass(frozen=True)
class AuditEntry:
    """One audit row with its sentence and its participant's code (None: no participant)."""

    row: AuditLog
    sentence: str
    code: str | None


@dataclass(frozen=True)
class AuditEntries:
    """One page of the audit log under its filters: the entries, and whether more follow."""

    entries: list[AuditEntry]
    page: int
    more: bool
    kinds: list[str]
    """Every kind the log holds (the filter's choices)."""


def audit_entries(
    engine: Engine,
    protocol: Protocol,
    *,
    kind: str = "",
    code: str = "",
    day: date | None = None,
    page: int = 1,
    size: int = 100,
) -> AuditEntries:
    """Page ``page`` (from 1) of ``size`` audit rows, newest first, as sentences; only rows of
    ``kind``, of participant ``code`` and of ``day`` (UTC) where given."""
    from hcsf.services.audit_words import sentence
    from hcsf.store.models import Participant
    from hcsf.store.participants import get_participant

    labels = {c.code: c.label for c in protocol.conditions}
    query = select(AuditLog).order_by(AuditLog.id.desc())
    with read_only(engine) as s:
        if kind:
            query = query.where(AuditLog.action == kind)
        if code:
            person = get_participant(s, protocol.study.id, code)
            query = query.where(AuditLog.participant_id == person.id)
        if day is not None:
            start = datetime.combine(day, time(), UTC)
            query = query.where(AuditLog.at >= start, AuditLog.at < start + timedelta(days=1))
        rows = list(s.scalars(query.offset((page - 1) * size).limit(size + 1)).all())
        ids = {r.participant_id for r in rows if r.participant_id is not None}
        codes = dict(s.execute(select(Participant.id, Participant.code)
                               .where(Participant.id.in_(ids))).all()) if ids else {}  # fmt: skip
        kinds = list(s.scalars(select(AuditLog.action).distinct().order_by(AuditLog.action)))
    entries = [AuditEntry(r, sentence(r, codes.get(r.participant_id), labels),
                          codes.get(r.participant_id)) for r in rows[:size]]  # fmt: skip
    return AuditEntries(entries, page, len(rows) > size, kinds)

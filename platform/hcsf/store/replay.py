"""A recorded run read back for its replay: the run's header, a window of its steps as columns,
and its events (laps, failures, resets from the event table; pauses from the audit trail).

Heading is not stored with a step: it is the direction of travel, ``atan2`` of the step to the
next position (held over a standstill or a reset's jump), computed here for the drive view's
scene. A window is read in one query on the (run, step) key, so any window of an 18,000-step run
costs the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sqlalchemy import Float, Integer, Numeric, cast, func, select, type_coerce
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.store.models import AuditLog, Participant
from hcsf.store.runs import RunRow
from hcsf.store.session_models import Event, SessionRun, Step

REPLAY_COLUMNS: tuple[str, ...] = (
    "step", "t", "human_steer", "human_throttle", "human_brake", "steer", "throttle", "brake",
    "v", "lam", "intervened", "speed", "margin", "x", "y",
)  # fmt: skip
"""The stored step columns a replay reads; ``heading`` is added (derived, see the docstring)."""
WINDOW_COLUMNS: tuple[str, ...] = (*REPLAY_COLUMNS, "heading")
PAUSE_ACTIONS = {"session_paused": "pause", "session_resumed": "resume"}
"""Audit actions shown as events of a run, and the event kind each becomes."""
STILL_M = 0.01
"""A move shorter than this (a standstill) keeps the previous heading."""
JUMP_M = 20.0
"""A move longer than this between two ticks is a reset: it gives no heading either."""
_DIGITS = 4


class RunNotFound(HcsfError):
    """No run of that id in this study (the web answers 404)."""


@dataclass(frozen=True)
class RunEvent:
    """One marked moment: ``kind`` (lap, out_of_track, collision, reset, pause, resume) at ``t``,
    the first recorded tick at or after it (``step``) and the event's value (a lap's time)."""

    t: float
    step: int
    kind: str
    value: float | None


def find_run(session: Session, study_id: str, run_id: int) -> RunRow:
    """The run ``run_id`` of study ``study_id`` with its recorded step count; RunNotFound when it
    does not exist or belongs to another study."""
    row = session.execute(
        select(SessionRun, Participant.code)
        .join(Participant, Participant.id == SessionRun.participant_id)
        .where(SessionRun.id == run_id, SessionRun.study_id == study_id)
    ).first()
    if row is None:
        raise RunNotFound(f"no recorded run {run_id} in study {study_id!r}")
    run, code = row
    steps = session.scalar(select(func.count()).where(Step.session_run_id == run_id)) or 0
    return RunRow(run.id, code, run.session, run.condition, run.status, run.rig, int(steps),
                  run.duration_s, run.started_at)  # fmt: skip


def check_run(session: Session, study_id: str, run_id: int) -> None:
    """RunNotFound unless run ``run_id`` is study ``study_id``'s: a window's check, one lookup by
    key (``find_run`` also counts the run's steps, a scan of them all)."""
    found = session.scalar(
        select(SessionRun.id).where(SessionRun.id == run_id, SessionRun.study_id == study_id)
    )
    if found is None:
        raise RunNotFound(f"no recorded run {run_id} in study {study_id!r}")


def run_ids(session: Session, study_id: str, code: str) -> dict[int, int]:
    """Session number → run id of participant ``code``'s recorded runs."""
    rows = session.execute(
        select(SessionRun.session, SessionRun.id)
        .join(Participant, Participant.id == SessionRun.participant_id)
        .where(Participant.study_id == study_id, Participant.code == code)
    ).all()
    return {number: run_id for number, run_id in rows}


def step_window(session: Session, run_id: int, start: int, stop: int) -> dict[str, list]:
    """Steps ``start`` ≤ step < ``stop`` of a run as columns (WINDOW_COLUMNS), floats rounded to
    4 digits, ``intervened`` as 0/1; empty columns beyond the recorded steps."""
    table = Step.__table__
    rows = session.execute(
        select(*_compact_columns(session.get_bind().dialect.name))
        .where(table.c.session_run_id == run_id, table.c.step >= start - 1, table.c.step <= stop)
        .order_by(table.c.step)
    ).all()
    read = dict(zip(REPLAY_COLUMNS, zip(*rows, strict=True), strict=True)) if rows else {}
    if not read:
        return {name: [] for name in WINDOW_COLUMNS}
    headings = _headings(read["x"], read["y"])
    steps = read["step"]
    lo = next(i for i, k in enumerate(steps) if k >= start) if steps[-1] >= start else len(steps)
    hi = next((i for i, k in enumerate(steps) if k >= stop), len(steps))
    columns = {name: list(read[name][lo:hi]) for name in REPLAY_COLUMNS}
    columns["heading"] = [round(h, _DIGITS) for h in headings[lo:hi]]
    return columns


def _compact_columns(dialect: str) -> list:
    """The columns as the window sends them, made so by the database (a Python loop over each
    value took most of a window's time): numbers to 4 digits, ``intervened`` as 0/1."""
    table = Step.__table__
    out = []
    for name in REPLAY_COLUMNS:
        c = table.c[name]
        if name == "step":
            out.append(c)
        elif name == "intervened":
            out.append(cast(c, Integer).label(name))
        elif dialect == "sqlite":
            out.append(type_coerce(func.round(c, _DIGITS), Float).label(name))
        else:  # PostgreSQL rounds numerics only
            out.append(cast(func.round(cast(c, Numeric), _DIGITS), Float).label(name))
    return out


def _headings(xs: list[float], ys: list[float]) -> list[float]:
    """The direction of travel at each position (toward the next one), held where the car stands
    or jumps; before the first move, the first move's."""
    n = len(xs)
    out: list[float | None] = [None] * n
    for i in range(n):
        j = i + 1 if i + 1 < n else i
        k = i if i + 1 < n else i - 1
        if k < 0:
            break
        dx, dy = xs[j] - xs[k], ys[j] - ys[k]
        if STILL_M <= math.hypot(dx, dy) <= JUMP_M:
            out[i] = math.atan2(dy, dx)
    first = next((h for h in out if h is not None), 0.0)
    held = []
    for h in out:
        first = h if h is not None else first
        held.append(first)
    return held


def run_events(session: Session, run_id: int) -> list[RunEvent]:
    """The run's events and its pauses (from the audit trail), in time order, each with its tick."""
    found = [
        (e.t, e.kind, e.value)
        for e in session.scalars(select(Event).where(Event.session_run_id == run_id))
    ]
    participant = session.scalar(select(SessionRun.participant_id).where(SessionRun.id == run_id))
    audits = session.scalars(
        select(AuditLog).where(
            AuditLog.participant_id == participant, AuditLog.action.in_(PAUSE_ACTIONS)
        )
    )
    for row in audits:
        detail = row.detail or {}
        if detail.get("session_run_id") == run_id and isinstance(detail.get("t"), int | float):
            found.append((float(detail["t"]), PAUSE_ACTIONS[row.action], None))
    table = Step.__table__
    out = []
    for t, kind, value in sorted(found, key=lambda e: e[0]):
        at = select(func.min(table.c.step)).where(table.c.session_run_id == run_id,
                                                  table.c.t >= t - 1e-6)  # fmt: skip
        last = select(func.max(table.c.step)).where(table.c.session_run_id == run_id)
        step = session.scalar(at)
        step = session.scalar(last) if step is None else step
        out.append(RunEvent(round(t, 3), step or 0, kind, value))
    return out

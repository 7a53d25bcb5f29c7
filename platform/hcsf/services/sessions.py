"""Starting, listing and auditing session runs: the use cases of ``hcsf session`` and the live host.

Every start goes through ``check_start`` (hcsf.study.starts: the runs a dead runner left
running marked interrupted, then the store's rules asked) before a rig is touched, and its
answer goes with the run into ``run_checked``, so that the runner does not check again.

Example::

    start = check_start(engine, protocol, "P001", 1, actor="alice")    # refused: HcsfError
    result = run_checked(engine, protocol, start, rig=rig, source=source, clock=clock,
                         monitor=monitor, actor="alice")
    record_run_event(engine, protocol, "P001", 1, "session_paused", "alice", t=12.5)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from sqlalchemy import Engine, select

from hcsf.protocol import Protocol
from hcsf.store import audit
from hcsf.store.db import read_only, transaction
from hcsf.store.models import Participant
from hcsf.store.run_lock import is_orphan, sweep_orphans
from hcsf.store.runs import RunRow, list_runs
from hcsf.store.session_models import SessionRun
from hcsf.study.starts import StartCheck, check_start

if TYPE_CHECKING:  # the runner loads numpy, the filters and the rig: only when driving
    from hcsf.study.runner import RunResult

__all__ = [
    "ListedRun",
    "StartCheck",
    "check_start",
    "listed_runs",
    "record_run_event",
    "run_checked",
    "sweep_interrupted",
]


def run_checked(engine: Engine, protocol: Protocol, start: StartCheck, **drive: Any) -> RunResult:
    """Drive the session ``start`` allowed (``drive``: run_session's rig, source, clock,
    monitor, actor and options), without checking it again."""
    from hcsf.study.runner import run_session

    return run_session(engine, protocol, start.code, start.number, checked=start, **drive)


def sweep_interrupted(engine: Engine, protocol: Protocol, actor: str) -> list[int]:
    """Mark the study's runs whose runner died ``interrupted`` (audited as ``actor``); their ids."""
    study = protocol.study
    return sweep_orphans(engine, study.id, actor, study.control_rate_hz)


def record_run_event(
    engine: Engine, protocol: Protocol, code: str, number: int, action: str, actor: str,
    **detail: object,
) -> int | None:  # fmt: skip
    """An audit row of session ``number`` of ``code`` naming its run (None before the run is
    opened) and the session number; returns the run's id."""
    study_id = protocol.study.id
    with transaction(engine) as s:
        participant_id = s.scalar(
            select(Participant.id).where(Participant.study_id == study_id, Participant.code == code)
        )
        run_id = s.scalar(
            select(SessionRun.id).where(
                SessionRun.participant_id == participant_id, SessionRun.session == number
            )
        )
        audit.record(s, action, actor, study_id=study_id, participant_id=participant_id,
                     session_run_id=run_id, session_number=number, **detail)  # fmt: skip
    return run_id


@dataclass(frozen=True)
class ListedRun:
    """A run of the study, and whether it is ``running`` with no runner holding it any more."""

    run: RunRow
    orphan: bool


def listed_runs(engine: Engine, protocol: Protocol) -> list[ListedRun]:
    """The study's session runs in order, each ``running`` one checked for a live runner."""
    with read_only(engine) as s:
        rows = list_runs(s, protocol.study.id)
    return [ListedRun(r, r.status == "running" and is_orphan(engine, r.id)) for r in rows]

"""The start check of a session, written once: what every way of starting a session runs first.

``check_start`` marks the study's runs left ``running`` by a dead runner ``interrupted`` (so
that they count as driven) and then asks the store's rules whether session N of a participant
may start, in a transaction that is rolled back: nothing of the session is written. The
command line and the live host call it through ``hcsf.services.sessions`` before they touch a
rig, and hand its answer to ``hcsf.study.runner.run_session``, which then does not check
again; a caller that hands none (a simulated study, a test) gets the same check there.

Example::

    start = check_start(engine, protocol, "P001", 1, actor="alice")
    start.condition      # "hcsf": the condition the session would run
    start.interrupted    # [12]: runs found without a runner and marked interrupted
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from sqlalchemy import Engine
from sqlalchemy.orm import sessionmaker

from hcsf.protocol import Protocol
from hcsf.store.db import database_errors
from hcsf.store.run_lock import sweep_orphans
from hcsf.store.studies import ensure_study
from hcsf.study.schedule import start_session


@dataclass(frozen=True)
class StartCheck:
    """A start the store's rules allow: who, which session, under which condition, and the runs
    the check found without a runner (marked interrupted)."""

    code: str
    number: int
    condition: str
    interrupted: list[int] = field(default_factory=list)


def check_can_start(engine: Engine, protocol: Protocol, code: str, number: int) -> str:
    """The condition session ``number`` of ``code`` would run, or the store's refusal.

    Runs the store's own checks (unknown session or participant, no group, out of order,
    already started) in a transaction that is rolled back: nothing is written. Call it before
    building a rig, so that a refused start never touches one.
    """
    factory = sessionmaker(engine, expire_on_commit=False)
    with database_errors(engine), factory() as s:
        try:
            study = ensure_study(s, protocol, "check")
            return start_session(s, protocol, study, code, number, "check", "check").condition
        finally:
            s.rollback()


def check_start(
    engine: Engine,
    protocol: Protocol,
    code: str,
    number: int,
    actor: str,
    swept: Callable[[list[int]], None] | None = None,
) -> StartCheck:
    """Sweep the runs a dead runner left running (audited as ``actor``; ``swept`` is told
    their ids at once, also when the start is then refused), then check the start; refusals
    are ``HcsfError``s that write nothing of the session."""
    study = protocol.study
    interrupted = sweep_orphans(engine, study.id, actor, study.control_rate_hz)
    if swept is not None:
        swept(interrupted)
    condition = check_can_start(engine, protocol, code, number)
    return StartCheck(code=code, number=number, condition=condition, interrupted=interrupted)

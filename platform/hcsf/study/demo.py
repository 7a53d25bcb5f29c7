"""Demo studies through the real store, each on a database of its own.

- ``run_demo`` (``hcsf demo``): register paper-like participants, assign them, export.
- ``build_demo_study`` (``hcsf serve --demo``, ``make run``): a small simulated study through
  ``hcsf simulate-study``'s code, a few participants waiting for a live session, and a demo
  experimenter account, so that every dashboard page has real data in it.

Every step goes through the same functions the lab's commands use.
"""

from __future__ import annotations

import secrets
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from sqlalchemy import Engine

from hcsf.protocol import Protocol
from hcsf.store import migrate
from hcsf.store.db import transaction
from hcsf.store.export import ExportSummary, export_study
from hcsf.store.participants import add_participant
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import assign
from hcsf.study.balance import BalanceTable, study_balance

if TYPE_CHECKING:
    from hcsf.study.simulate import Outcome


@dataclass(frozen=True)
class DemoResult:
    balance: BalanceTable
    export: ExportSummary


def paper_like_skills(n: int, seed: int) -> list[int]:
    """Skill levels 1–5 with mean ≈ 2.2 and sd ≈ 0.7, like the paper's 83 participants."""
    rng = np.random.default_rng(seed)
    return np.clip(np.rint(rng.normal(2.2, 0.7, size=n)), 1, 5).astype(int).tolist()


def run_demo(
    engine: Engine, protocol: Protocol, out: Path, n: int = 83, seed: int = 0
) -> DemoResult:
    """Migrate, register `n` participants P001…, assign each, and export to `out`."""
    migrate.upgrade(engine)
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "demo")
        for i, skill in enumerate(paper_like_skills(n, seed), start=1):
            add_participant(s, study.id, f"P{i:03d}", skill, "demo")
            assign(s, protocol, study, f"P{i:03d}", "demo")
        balance = study_balance(s, protocol)
    summary = export_study(engine, protocol.study.id, out, "demo")
    return DemoResult(balance, summary)


DEMO_ACTOR = "demo"
DEMO_USER = "demo"


@dataclass(frozen=True)
class DemoStudy:
    """A simulated demo study ready to serve: who was simulated, who waits for a live session,
    and the demo experimenter's login."""

    simulated: list[str]
    failed: list[str]
    waiting: list[str]
    username: str
    password: str


def build_demo_study(
    url: str,
    protocol_dir: Path | None,
    *,
    participants: int = 12,
    waiting: int = 2,
    minutes_scale: float = 0.05,
    seed: int = 0,
    workers: int | None = None,
    on_done: Callable[[Outcome], None] | None = None,
) -> DemoStudy:
    """Simulate ``participants`` through the whole protocol (``hcsf simulate-study``'s code) into
    the new database ``url``, register and assign ``waiting`` more with nothing driven (their
    first session can be started live from the dashboard), and add the demo's experimenter
    account with a random password."""
    from hcsf.protocol import load_protocol
    from hcsf.store.accounts import add_experimenter
    from hcsf.store.db import make_engine
    from hcsf.study.simulate import CODE_FORMAT, SimulationConfig, prepare, run_participants

    cfg = SimulationConfig(
        url=url,
        protocol_dir=str(protocol_dir) if protocol_dir is not None else None,
        seed=seed,
        minutes_scale=minutes_scale,
    )
    outcomes = run_participants(prepare(cfg, participants), workers=workers, on_done=on_done)
    protocol = load_protocol(protocol_dir)
    codes = [CODE_FORMAT.format(participants + i) for i in range(1, waiting + 1)]
    password = secrets.token_urlsafe(12)
    engine = make_engine(url)
    try:
        with transaction(engine) as s:
            study = ensure_study(s, protocol, DEMO_ACTOR)
            for code, skill in zip(codes, paper_like_skills(waiting, seed), strict=True):
                add_participant(s, study.id, code, skill, DEMO_ACTOR)
                assign(s, protocol, study, code, DEMO_ACTOR)
            add_experimenter(s, DEMO_USER, password, DEMO_ACTOR, "Demo experimenter")
    finally:
        engine.dispose()
    return DemoStudy(
        simulated=[o.code for o in outcomes if not o.error],
        failed=[f"{o.code}: {o.error}" for o in outcomes if o.error],
        waiting=codes,
        username=DEMO_USER,
        password=password,
    )

"""A demo study through the real store: register paper-like participants, assign them, export.

What `make run` shows until the live session runner exists: every step goes
through the same functions the lab's commands use, on a database of its own.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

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

"""Replicated simulated studies (``hcsf simulate-study --replications R``): R independent
studies, each its own SQLite database and export in a folder of its own (docs/simulate.md).

Replication r (1-based) is a whole `hcsf.study.simulate` study with the seed
``replication_seed(seed, r)``, run in one process (one core), so a batch of them maps onto
local processes or Ray tasks with `hcsf.tasks.map_tasks`. A replication is built under
``.rep-NNN.partial`` and renamed to ``rep-NNN`` when its export is written: a re-run of a task
whose worker was killed removes what the killed attempt left and starts again, so a folder
``rep-NNN`` always holds exactly one whole study.
"""

from __future__ import annotations

import hashlib
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from hcsf.protocol import load_protocol
from hcsf.store.db import make_engine
from hcsf.store.export import export_study
from hcsf.study.simulate import (
    ACTOR,
    SimulationConfig,
    SimulationError,
    check_config,
    prepare,
    release_worker,
    run_participants,
    seed_for,
)

FOLDER_FORMAT = "rep-{:03d}"
SUMMARY_COLUMNS = ("replication", "seed", "participants", "failed", "sessions", "answers",
                   "digest")  # fmt: skip
_REPLICATION = 0x5245  # the first word of a replication's seed entropy ("RE")
DIGEST_KEYS = {
    "participants.csv": ["participant"],
    "sessions.csv": ["participant", "session"],
    "events.csv": ["participant", "session", "t", "kind"],
    "responses.csv": ["participant", "session", "item"],
    "steps.parquet": ["participant", "session", "step"],
}
"""The export files a replication's digest covers, each with the key it is sorted by."""


def replication_seed(seed: int, replication: int) -> int:
    """The seed of replication ``replication`` (1-based) of a batch seeded ``seed``."""
    return seed_for(seed, _REPLICATION, replication)


@dataclass(frozen=True)
class ReplicationJob:
    """One replication to run: plain, picklable values (a Ray task's argument)."""

    replication: int
    seed: int
    participants: int
    folder: str
    protocol_dir: str | None = None
    minutes_scale: float = 1.0
    model_path: str | None = None


@dataclass
class ReplicationOutcome:
    """What one replication stored (one row of ``replications.csv``)."""

    replication: int
    seed: int
    participants: int
    failed: list[str] = field(default_factory=list)
    sessions: int = 0
    answers: int = 0
    digest: str = ""
    """sha256 of the export's data, wall-clock columns left out: same seed, same digest."""


def plan(
    seed: int,
    replications: int,
    participants: int,
    out: Path,
    *,
    protocol_dir: str | None = None,
    minutes_scale: float = 1.0,
    model_path: str | None = None,
) -> list[ReplicationJob]:
    """The jobs of a batch, checked before anything runs: ``out`` must be new or empty."""
    if replications < 1:
        raise SimulationError(f"--replications must be at least 1, got {replications}")
    check_config(SimulationConfig("sqlite://", protocol_dir, seed, minutes_scale, model_path),
                 participants)  # fmt: skip
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise SimulationError(f"--out {out}: already exists and is not an empty folder")
    folder = out.resolve()
    jobs = []
    for r in range(1, replications + 1):
        where = str(folder / FOLDER_FORMAT.format(r))
        seed_r = replication_seed(seed, r)
        jobs.append(ReplicationJob(r, seed_r, participants, where, protocol_dir, minutes_scale,
                                   model_path))  # fmt: skip
    return jobs


def run_replication(job: ReplicationJob) -> ReplicationOutcome:
    """One whole simulated study into ``job.folder`` (``study.sqlite`` and ``export/``)."""
    final = Path(job.folder)
    staging = final.with_name(f".{final.name}.partial")
    shutil.rmtree(staging, ignore_errors=True)  # what a killed attempt of this task left
    shutil.rmtree(final, ignore_errors=True)
    staging.mkdir(parents=True)
    cfg = SimulationConfig(url=f"sqlite:///{staging / 'study.sqlite'}",
                           protocol_dir=job.protocol_dir, seed=job.seed,
                           minutes_scale=job.minutes_scale, model_path=job.model_path)  # fmt: skip
    try:
        outcomes = run_participants(prepare(cfg, job.participants), workers=1)
    finally:
        release_worker()
    engine = make_engine(cfg.url)
    try:
        export_study(engine, load_protocol(job.protocol_dir).study.id, staging / "export", ACTOR)
    finally:
        engine.dispose()
    staging.rename(final)
    return ReplicationOutcome(
        job.replication, job.seed, job.participants,
        failed=[o.code for o in outcomes if o.error],
        sessions=sum(len(o.sessions) for o in outcomes),
        answers=sum(o.answers for o in outcomes),
        digest=export_digest(final / "export"),
    )  # fmt: skip


def export_digest(export: Path) -> str:
    """sha256 of the export's participants, sessions, events, responses and steps, without what
    a clock decides (the ``*_at`` columns, the steps' ``latency_ms``), each sorted by its key."""
    import pandas as pd

    digest = hashlib.sha256()
    for name, key in DIGEST_KEYS.items():
        path = export / name
        if name.endswith(".csv"):
            frame = pd.read_csv(path, keep_default_na=False, dtype=str)
        else:
            frame = pd.read_parquet(path).drop(columns=["latency_ms"]).astype(str)
        frame = frame.drop(columns=[c for c in frame if c.endswith("_at")])
        frame = frame.sort_values(key, kind="stable", ignore_index=True)
        digest.update(f"{name}:{','.join(frame.columns)}\n".encode())
        digest.update(frame.to_csv(index=False, header=False).encode())
    return digest.hexdigest()


def write_summary(out: Path, outcomes: list[ReplicationOutcome]) -> Path:
    """``replications.csv`` in ``out``: one row per replication, in replication order."""
    from hcsf.files import write_atomic

    lines = [",".join(SUMMARY_COLUMNS)]
    for o in outcomes:
        failed = " ".join(o.failed)
        lines.append(f"{o.replication},{o.seed},{o.participants},{failed},{o.sessions},"
                     f"{o.answers},{o.digest}")  # fmt: skip
    return write_atomic(out / "replications.csv", "\n".join(lines) + "\n")

"""Benchmark: assignment balance over 1,000 simulated recruitments, and bulk step writes into SQLite.

Run with `make bench BENCH=store`. Prints a table and writes out/bench/store.json.
"""

from __future__ import annotations

import json
import os
import platform
import sqlite3
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from hcsf.store import migrate
from hcsf.store.db import make_engine
from hcsf.store.steps import VALUE_COLUMNS, StepWriter
from hcsf.study.randomization import allocate, draw_for

ARMS = ("hcsf", "lrsf", "unassisted")
RECRUITMENTS = 1_000
PARTICIPANTS = 83
STEPS = 1_000_000


def paper_like_skills(rng: np.random.Generator, n: int) -> list[int]:
    """Skills on levels 1–5 with mean ≈ 2.2 and sd ≈ 0.7, like the paper's groups."""
    return np.clip(np.rint(rng.normal(2.2, 0.7, size=n)), 1, 5).astype(int).tolist()


def recruit(
    method: str, skills: list[int], seed: int, version: str | None = None
) -> tuple[list[tuple[str, int]], int, int]:
    """Allocations, how many had probability 1, and the widest size range on the way."""
    history: list[tuple[str, int]] = []
    forced = widest = 0
    counts = dict.fromkeys(ARMS, 0)
    for k, skill in enumerate(skills):
        result = allocate(method, ARMS, history, skill, draw_for(seed, k), version=version)
        forced += result.probability == 1.0
        history.append((result.arm, skill))
        counts[result.arm] += 1
        widest = max(widest, max(counts.values()) - min(counts.values()))
    return history, forced, widest


def balance() -> dict:
    out = {}
    variants = {
        "minimization": ("minimization", None),
        "minimization_v1": ("minimization", "1"),  # before the size-cap fallback fix
        "permuted_block": ("permuted_block", None),
    }
    for name, (method, version) in variants.items():
        sizes_ok = means_ok = forced = cap_held = 0
        worst_mean_gap = 0.0
        start = time.perf_counter()
        for run in range(RECRUITMENTS):
            skills = paper_like_skills(np.random.default_rng(run), PARTICIPANTS)
            history, f, widest = recruit(method, skills, seed=10_000 + run, version=version)
            cap_held += widest <= 2
            sizes = [sum(arm == a for arm, _ in history) for a in ARMS]
            means = [np.mean([s for arm, s in history if arm == a]) for a in ARMS]
            gap = max(means) - min(means)
            sizes_ok += min(sizes) >= 25 and max(sizes) <= 29
            means_ok += gap <= 0.15
            forced += f
            worst_mean_gap = max(worst_mean_gap, gap)
        out[name] = {
            "sizes_within_25_29": sizes_ok / RECRUITMENTS,
            "size_range_le_2_throughout": cap_held / RECRUITMENTS,
            "mean_skill_gap_le_0.15": means_ok / RECRUITMENTS,
            "worst_mean_skill_gap": round(worst_mean_gap, 3),
            "deterministic_allocations": forced / (RECRUITMENTS * PARTICIPANTS),
            "seconds": round(time.perf_counter() - start, 2),
        }
    return out


def _rows(n: int, rng: np.random.Generator) -> list[dict]:
    values = rng.random((n, 12)).tolist()  # Python floats, as the runner hands them over
    return [
        dict(step=i, t=i / 30, human_steer=v[0], human_throttle=v[1], human_brake=v[2], steer=v[3],
             throttle=v[4], brake=v[5], intervened=bool(v[6] > 0.7), q_human=v[7], v=v[8], lam=v[9],
             latency_ms=0.1, margin=v[10] * 5, x=i * 0.5, y=v[11] * 100, z=0.0, speed=40.0,
             opponent_distance=20.0, lap=i // 3000, candidate_index=int(v[9] * 1999),
             constraint_met=True, fault=None)
        for i, v in enumerate(values)
    ]  # fmt: skip


def _prepare(path: Path):
    engine = make_engine(f"sqlite:///{path}")
    migrate.upgrade(engine)
    with engine.begin() as conn:
        conn.exec_driver_sql("INSERT INTO study VALUES ('b', '', '{}', '', 1, '2026-01-01')")
        conn.exec_driver_sql("INSERT INTO protocol_session VALUES ('b', 1, 300, 'unassisted')")
        conn.exec_driver_sql("INSERT INTO condition VALUES ('b', 'unassisted', 'None', 'none')")
        conn.exec_driver_sql(
            "INSERT INTO participant (study_id, code, skill, created_at) VALUES ('b', 'P1', 2, '2026')"
        )
        conn.exec_driver_sql(
            "INSERT INTO session_run (study_id, participant_id, session, condition, status, rig, started_at)"
            " VALUES ('b', 1, 1, 'unassisted', 'running', 'bench', '2026')"
        )
    return engine


def _write_with_writer(path: Path, rows: list[dict]) -> float:
    engine = _prepare(path)
    start = time.perf_counter()
    with StepWriter(engine, 1) as writer:
        for row in rows:
            writer.append(row)
    seconds = time.perf_counter() - start
    engine.dispose()
    return seconds


def _write_raw(path: Path, tuples: list[tuple]) -> float:
    """Baseline: plain sqlite3 executemany of the same tuples, same pragmas and batch size."""
    _prepare(path).dispose()
    marks = ", ".join("?" for _ in range(len(VALUE_COLUMNS) + 1))
    conn = sqlite3.connect(path, isolation_level=None)
    for pragma in ("PRAGMA journal_mode=WAL", "PRAGMA synchronous=FULL", "PRAGMA foreign_keys=ON"):
        conn.execute(pragma)
    start = time.perf_counter()
    for i in range(0, len(tuples), 1024):
        conn.execute("BEGIN IMMEDIATE")
        conn.executemany(f"INSERT INTO step VALUES ({marks})", tuples[i : i + 1024])
        conn.execute("COMMIT")
    seconds = time.perf_counter() - start
    conn.close()
    return seconds


def bulk_writes(repeats: int = 3) -> dict:
    """Writer and raw baseline alternated `repeats` times on fresh files; best and median of each."""
    rows = _rows(STEPS, np.random.default_rng(0))
    tuples = [(1, *(r[c] for c in VALUE_COLUMNS)) for r in rows]
    writer_s, raw_s = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeats):
            writer_s.append(_write_with_writer(Path(tmp) / f"writer{k}.sqlite", rows))
            raw_s.append(_write_raw(Path(tmp) / f"raw{k}.sqlite", tuples))
        with sqlite3.connect(Path(tmp) / "writer0.sqlite") as conn:
            conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            conn.execute("VACUUM")
        size = (Path(tmp) / "writer0.sqlite").stat().st_size
    return {
        "steps": STEPS,
        "repeats": repeats,
        "writer_rows_per_s_best": round(STEPS / min(writer_s)),
        "writer_rows_per_s_median": round(STEPS / float(np.median(writer_s))),
        "raw_sqlite3_rows_per_s_best": round(STEPS / min(raw_s)),
        "raw_sqlite3_rows_per_s_median": round(STEPS / float(np.median(raw_s))),
        "writer_vs_raw_median": round(float(np.median(raw_s)) / float(np.median(writer_s)), 3),
        "bytes_per_step": round(size / STEPS, 1),
    }


def main() -> None:
    results = {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "load_average_at_start": os.getloadavg()[0],
        "balance": balance(),
        "bulk_writes": bulk_writes(),
    }
    print(json.dumps(results, indent=2))
    out = Path("out/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "store.json").write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark: the session runner on the wall clock (tick lateness) and on the virtual clock.

Run with `make bench BENCH=runner`. Two parts, each on a fresh SQLite file:

1. **Wall clock**: session 2 of an HCSF participant at 30 Hz with a synthetic driver (skill 3),
   ``BENCH_RUNNER_SECONDS`` (60) seconds of it (issue 13 asks for a 10-minute session; that
   is too long for the shared machine today). Reports tick lateness p50 / p99 / max, late
   ticks (over one period), whether every tick ran, and the shares of the 33.3 ms tick taken by
   the loop's own work, the filter's decision and the background writer's transactions.
2. **Virtual clock**: one participant's whole protocol (5 + 10 + 5 minutes, 36,000 ticks) at
   ``BENCH_RUNNER_SCALE`` (1.0) of the durations; baseline in the same run: the same drives
   through ``hcsf.study.simulated_drive.drive`` (no store, no rig layer), the path simulated
   studies took before the runner.

Prints and writes out/bench/runner.json.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from sqlalchemy import select

from hcsf.protocol import load_protocol, packaged_protocol_dir
from hcsf.rig import EmbeddedRig, SyntheticInput
from hcsf.safety.training.setup import load_default_monitor
from hcsf.sim.drivers import SyntheticDriver
from hcsf.sim.track_io import default_circuit
from hcsf.store import migrate, steps
from hcsf.store.db import make_engine, read_only, transaction
from hcsf.store.models import Step
from hcsf.store.participants import add_participant
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import override
from hcsf.study.clock import VirtualClock, WallClock
from hcsf.study.conditions import filter_for
from hcsf.study.runner import run_session
from hcsf.study.simulated_drive import drive

REPO_ROOT = Path(__file__).resolve().parents[2]
SECONDS = float(os.environ.get("BENCH_RUNNER_SECONDS", "60"))
SCALE = float(os.environ.get("BENCH_RUNNER_SCALE", "1.0"))


class TimedWallClock(WallClock):
    """The wall clock, also timing the loop's work per tick (from a tick's start to the next wait)."""

    def __init__(self, hz: float) -> None:
        super().__init__(hz)
        self.busy: list[float] = []
        self._began: float | None = None

    def wait(self, k: int) -> float:
        now = time.perf_counter()
        if self._began is not None:
            self.busy.append(now - self._began)
        late = super().wait(k)
        self._began = time.perf_counter()
        return late


class FlushTimer:
    """Wall time spent in the store writer's transactions (the background thread's work)."""

    def __init__(self) -> None:
        self.seconds, self.batches = 0.0, 0
        self._flush = steps.StepWriter.flush
        timer = self

        def timed(writer: steps.StepWriter) -> None:
            started = time.perf_counter()
            had = bool(writer._buffer)
            timer._flush(writer)
            if had:
                timer.seconds += time.perf_counter() - started
                timer.batches += 1

        steps.StepWriter.flush = timed  # type: ignore[method-assign]


def lab(folder: Path, codes: list[str]):
    """A fresh study with these participants all in the HCSF group."""
    protocol = load_protocol(packaged_protocol_dir())
    engine = make_engine(f"sqlite:///{folder / 'study.sqlite'}")
    migrate.upgrade(engine)
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "bench")
        for code in codes:
            add_participant(s, study.id, code, 3, "bench")
            override(s, protocol, study, code, "hcsf", "benchmark", "bench")
    return protocol, engine


def drive_session(engine, protocol, monitor, code, number, clock, scale, seed=1):
    rig = EmbeddedRig(seed=seed)
    source = SyntheticInput.of_skill(rig, 3, session=number - 1, seed=seed)
    return run_session(engine, protocol, code, number, rig=rig, source=source, clock=clock,
                       monitor=monitor, actor="bench", minutes_scale=scale,
                       countdown_s=0.0)  # fmt: skip


def wall_clock_part(folder: Path, monitor) -> dict:
    protocol, engine = lab(folder, ["P001"])
    drive_session(engine, protocol, monitor, "P001", 1, VirtualClock(), 0.001)  # warm up
    flushes = FlushTimer()
    clock = TimedWallClock(protocol.study.control_rate_hz)
    scale = SECONDS / protocol.session(2).duration_s
    started = time.perf_counter()
    result = drive_session(engine, protocol, monitor, "P001", 2, clock, scale)
    wall = time.perf_counter() - started
    with read_only(engine) as s:
        latency = np.asarray(
            s.scalars(select(Step.latency_ms).where(Step.session_run_id == result.run_id)).all()
        )
    late = clock.lateness * 1e3
    period_ms = 1e3 / clock.hz
    busy = np.asarray(clock.busy) * 1e3
    return {
        "seconds": SECONDS,
        "ticks_expected": round(SECONDS * clock.hz),
        "steps_recorded": result.steps,
        "ticks_waited": int(late.size),
        "late_ticks": result.late_ticks,
        "interventions": result.interventions,
        "wall_s": round(wall, 2),
        "lateness_ms": {
            q: round(float(np.percentile(late, p)), 3)
            for q, p in (("p50", 50), ("p99", 99), ("max", 100))
        },
        "loop_work_ms": {
            q: round(float(np.percentile(busy, p)), 3)
            for q, p in (("p50", 50), ("p99", 99), ("max", 100))
        },
        "filter_ms": {
            "mean": round(float(latency.mean()), 3),
            "p99": round(float(np.percentile(latency, 99)), 3),
        },
        "share_of_tick": {
            "loop_work": round(float(busy.mean()) / period_ms, 4),
            "filter": round(float(latency.mean()) / period_ms, 4),
            "writer_thread": round(flushes.seconds / max(wall, 1e-9), 4),
        },
        "writer_batches": flushes.batches,
    }


def virtual_part(folder: Path, monitor) -> dict:
    protocol, engine = lab(folder, ["P001", "P002"])
    drive_session(engine, protocol, monitor, "P002", 1, VirtualClock(), 0.001)  # warm up
    sessions = {}
    for number in protocol.session_numbers:
        started = time.perf_counter()
        r = drive_session(engine, protocol, monitor, "P001", number, VirtualClock(), SCALE)
        sessions[number] = {"steps": r.steps, "seconds": round(time.perf_counter() - started, 2)}
    runner_total = sum(s["seconds"] for s in sessions.values())
    # baseline: the same drives through simulated_drive (one car, no rig layer, no store)
    track = default_circuit()
    base = {}
    for number in protocol.session_numbers:
        condition = protocol.condition(protocol.condition_for(number, "hcsf"))
        driver = SyntheticDriver(EmbeddedRig(seed=1).line, 3, session=number - 1, seed=1)
        started = time.perf_counter()
        drive(track, driver, [filter_for(condition, monitor)], ["P001"],
              protocol.session(number).duration_s * SCALE, session=number, seed=1)  # fmt: skip
        base[number] = round(time.perf_counter() - started, 2)
    db = folder / "study.sqlite"
    return {
        "minutes_scale": SCALE,
        "sessions": sessions,
        "runner_total_s": round(runner_total, 2),
        "baseline_simulated_drive_s": base,
        "baseline_total_s": round(sum(base.values()), 2),
        "database_bytes": db.stat().st_size
        + sum(p.stat().st_size for p in folder.glob("study.sqlite-*")),
    }


def main() -> None:
    monitor = load_default_monitor()
    with tempfile.TemporaryDirectory(prefix="hcsf-bench-runner-") as tmp:
        (Path(tmp) / "wall").mkdir()
        (Path(tmp) / "virtual").mkdir()
        wall = wall_clock_part(Path(tmp) / "wall", monitor)
        print(json.dumps({"wall_clock": wall}, indent=2), flush=True)
        virtual = virtual_part(Path(tmp) / "virtual", monitor)
        print(json.dumps({"virtual_clock": virtual}, indent=2), flush=True)
    out = {
        "date": datetime.now(UTC).isoformat(timespec="minutes"),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, load {os.getloadavg()}",
        "python": sys.version.split()[0],
        "wall_clock": wall,
        "virtual_clock": virtual,
    }
    target = REPO_ROOT / "out" / "bench" / "runner.json"
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(out, indent=2))
    print(f"wrote {target}")


if __name__ == "__main__":
    main()

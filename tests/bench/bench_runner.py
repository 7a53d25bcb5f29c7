"""Benchmark: the session runner on the wall clock (tick lateness) and on the virtual clock.

Run with `make bench BENCH=runner`. Two parts, each on a fresh SQLite file:

1. **Wall clock**: session 2 of an HCSF participant at 30 Hz with a synthetic driver (skill 3),
   ``BENCH_RUNNER_SECONDS`` (60) seconds of it (issue 13 asks for a 10-minute session; that
   is too long for the shared machine today). Reports tick lateness p50 / p99 / max, late
   ticks (over one period), whether every tick ran, the shares of the 33.3 ms tick taken by
   the loop's own work, the filter's decision and the background writer's transactions, and
   the garbage collector's pauses. Baseline in the same run: a bare loop that only sleeps to
   the same 30 Hz schedule (the operating system's own wake-up lateness on this machine).
2. **Virtual clock**: one participant's whole protocol (5 + 10 + 5 minutes, 36,000 ticks) at
   ``BENCH_RUNNER_SCALE`` (1.0) of the durations; baseline in the same run: the same drives
   through ``hcsf.study.simulated_drive.drive`` (no store, no rig layer), the path simulated
   studies took before the runner. Both share one track (its distance field is built once per
   process, as ``hcsf simulate-study``'s workers do) and report wall and CPU seconds: on a
   shared machine the CPU seconds, and the ratio of the two paths, are what compare.

Prints and writes out/bench/runner.json.
"""

from __future__ import annotations

import gc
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
from hcsf.safety.loading import load_monitor
from hcsf.sim.drivers import SyntheticDriver
from hcsf.sim.track_io import default_circuit
from hcsf.store import migrate, steps
from hcsf.store.db import make_engine, read_only, transaction
from hcsf.store.participants import add_participant
from hcsf.store.session_models import Step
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

    def start(self) -> None:
        super().start()
        self.started_at = self.due(0)  # before any hold() re-anchors the schedule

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


def drive_session(engine, protocol, monitor, track, code, number, clock, scale, seed=1):
    rig = EmbeddedRig(track, seed=seed)
    source = SyntheticInput.of_skill(rig, 3, session=number - 1, seed=seed)
    return run_session(engine, protocol, code, number, rig=rig, source=source, clock=clock,
                       monitor=monitor, actor="bench", minutes_scale=scale,
                       countdown_s=0.0)  # fmt: skip


class GcPauses:
    """Every garbage collection while it is installed: (generation, start, seconds) on the
    monotonic clock, so that those during the ticks can be told from the runner's own one
    before the countdown (``hcsf.study.runtime.heap_frozen``)."""

    def __init__(self) -> None:
        self.pauses: list[tuple[int, float, float]] = []
        self._started = 0.0
        gc.callbacks.append(self._callback)

    def _callback(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._started = time.monotonic()
        else:
            took = time.monotonic() - self._started
            self.pauses.append((info["generation"], self._started, took))

    def remove(self, ticks_from: float) -> dict:
        gc.callbacks.remove(self._callback)
        before = [p for p in self.pauses if p[1] < ticks_from]
        during = [p for p in self.pauses if p[1] >= ticks_from]
        return {
            "before_tick_0": [{"generation": g, "ms": round(s * 1e3, 1)} for g, _, s in before],
            "during_ticks": len(during),
            "full_during_ticks": sum(g == 2 for g, _, _ in during),
            "max_ms_during_ticks": round(max((s for _, _, s in during), default=0.0) * 1e3, 3),
        }


def bare_sleep_lateness(hz: float, ticks: int) -> np.ndarray:
    """Lateness (ms) of a loop that only sleeps to the same fixed schedule: the OS's share."""
    clock = WallClock(hz)
    clock.start()
    for k in range(ticks):
        clock.wait(k)
    return clock.lateness * 1e3


def percentiles(values: np.ndarray) -> dict:
    return {
        q: round(float(np.percentile(values, p)), 3)
        for q, p in (("p50", 50), ("p99", 99), ("max", 100))
    }


def wall_clock_part(folder: Path, monitor, track) -> dict:
    protocol, engine = lab(folder, ["P001"])
    drive_session(engine, protocol, monitor, track, "P001", 1, VirtualClock(), 0.001)  # warm up
    hz = protocol.study.control_rate_hz
    load_before = os.getloadavg()[0]
    bare = bare_sleep_lateness(hz, round(min(SECONDS, 10.0) * hz))
    flushes = FlushTimer()
    clock = TimedWallClock(hz)
    scale = SECONDS / protocol.session(2).duration_s
    pauses = GcPauses()
    started = time.perf_counter()
    result = drive_session(engine, protocol, monitor, track, "P001", 2, clock, scale)
    wall = time.perf_counter() - started
    gc_stats = pauses.remove(ticks_from=clock.started_at)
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
        "load_before_after": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "lateness_ms": percentiles(late),
        "baseline_bare_sleep_lateness_ms": percentiles(bare),
        "loop_work_ms": percentiles(busy),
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
        "gc": gc_stats,
    }


class Timer:
    """Wall and CPU (this process, all threads) seconds of a block."""

    def __enter__(self) -> Timer:
        self._wall, self._cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall = round(time.perf_counter() - self._wall, 2)
        self.cpu = round(time.process_time() - self._cpu, 2)


def virtual_part(folder: Path, monitor, track) -> dict:
    protocol, engine = lab(folder, ["P001", "P002"])
    drive_session(engine, protocol, monitor, track, "P002", 1, VirtualClock(), 0.001)  # warm up
    load_before = os.getloadavg()[0]
    sessions, base = {}, {}
    for number in protocol.session_numbers:
        with Timer() as t:
            r = drive_session(engine, protocol, monitor, track, "P001", number, VirtualClock(),
                              SCALE)  # fmt: skip
        sessions[number] = {"steps": r.steps, "seconds": t.wall, "cpu_s": t.cpu}
        # baseline, right after: the same drive through simulated_drive (one car, no rig
        # layer, no store)
        condition = protocol.condition(protocol.condition_for(number, "hcsf"))
        driver = SyntheticDriver(EmbeddedRig(track, seed=1).line, 3, session=number - 1, seed=1)
        with Timer() as t:
            drive(track, driver, [filter_for(condition, monitor)], ["P001"],
                  protocol.session(number).duration_s * SCALE, session=number, seed=1)  # fmt: skip
        base[number] = {"seconds": t.wall, "cpu_s": t.cpu}
    runner_cpu = sum(s["cpu_s"] for s in sessions.values())
    base_cpu = sum(b["cpu_s"] for b in base.values())
    ticks = sum(s["steps"] for s in sessions.values())
    db = folder / "study.sqlite"
    return {
        "minutes_scale": SCALE,
        "load_before_after": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "sessions": sessions,
        "runner_total_s": round(sum(s["seconds"] for s in sessions.values()), 2),
        "runner_total_cpu_s": round(runner_cpu, 2),
        "runner_cpu_ms_per_tick": round(runner_cpu / ticks * 1e3, 3),
        "baseline_simulated_drive_s": base,
        "baseline_total_s": round(sum(b["seconds"] for b in base.values()), 2),
        "baseline_total_cpu_s": round(base_cpu, 2),
        "cpu_ratio_runner_to_baseline": round(runner_cpu / max(base_cpu, 1e-9), 3),
        "full_protocol_cpu_s_projected": round(runner_cpu / SCALE, 1),
        "database_bytes": db.stat().st_size
        + sum(p.stat().st_size for p in folder.glob("study.sqlite-*")),
    }


def main() -> None:
    track = default_circuit()  # one track for every rig: its distance field is built once
    monitor = load_monitor(track=track)
    with tempfile.TemporaryDirectory(prefix="hcsf-bench-runner-") as tmp:
        (Path(tmp) / "wall").mkdir()
        (Path(tmp) / "virtual").mkdir()
        wall = wall_clock_part(Path(tmp) / "wall", monitor, track)
        print(json.dumps({"wall_clock": wall}, indent=2), flush=True)
        virtual = virtual_part(Path(tmp) / "virtual", monitor, track)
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

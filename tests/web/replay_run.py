"""A recorded run to replay, written the way the runner writes one: the session opened by the
study's rules, its steps through the batch writer, its events, its pauses as the live host
audits them, then closed. The car drives the rig's circuit along its centre line at 40 m/s; the
filter intervenes in stretches; at ``failure_at`` it leaves the track (negative margin, an
``out_of_track`` event) and is reset 30 m back."""

from __future__ import annotations

import math

from sqlalchemy import Engine

from hcsf.protocol import Protocol
from hcsf.services.participants import assign, register
from hcsf.services.sessions import record_run_event
from hcsf.store.db import transaction
from hcsf.store.models import Study
from hcsf.store.run_lock import RunLock
from hcsf.store.sessions import finish_session, record_events
from hcsf.store.steps import StepWriter
from hcsf.study.schedule import start_session
from hcsf.web.track_view import rig_track

SPEED = 40.0
RESET_BACK_M = 30.0


def participant(engine: Engine, protocol: Protocol, code: str) -> None:
    """Register ``code`` (skill 3) and assign it to a group."""
    register(engine, protocol, code, 3, "alice")
    assign(engine, protocol, code, "alice")


def intervened_at(t: float) -> bool:
    """The stretches where the filter steps in: about a fifth of the time."""
    return math.sin(t / 4.0) > 0.8


def step_row(i: int, t: float, s_m: float, failing: bool) -> dict:
    """One step at arc length ``s_m`` on the centre line."""
    track = rig_track()
    k = int(s_m / track.ds) % track.n_points
    on = intervened_at(t)
    lam = 0.25 + 0.5 * abs(math.sin(t)) if on else 0.0
    human = (0.3 * math.sin(t / 2.0), 0.6, 0.0)
    applied = (human[0] * (1 - lam), human[1] * (1 - lam), lam * 0.4)
    margin = -0.8 if failing else 1.5 + math.sin(t / 3.0)
    return {
        "step": i, "t": t, "human_steer": human[0], "human_throttle": human[1],
        "human_brake": human[2], "steer": applied[0], "throttle": applied[1], "brake": applied[2],
        "intervened": on, "q_human": 0.2, "v": 0.1 * margin, "lam": lam, "latency_ms": 1.0,
        "margin": margin, "x": float(track.cx[k]), "y": float(track.cy[k]), "z": 0.0,
        "speed": SPEED, "opponent_distance": None, "lap": int(s_m // track.length),
        "candidate_index": None, "constraint_met": None, "fault": None,
    }  # fmt: skip


def record_run(
    engine: Engine, protocol: Protocol, code: str, number: int, steps: int, *,
    failure_at: int | None = None, pause_at: int | None = None,
) -> int:  # fmt: skip
    """Session ``number`` of ``code`` with ``steps`` ticks, closed as completed; its run's id."""
    run_id, lock = open_recording(engine, protocol, code, number, steps, failure_at=failure_at,
                                  pause_at=pause_at)  # fmt: skip
    with transaction(engine) as s:
        finish_session(s, run_id, "completed", steps / protocol.study.control_rate_hz, "alice")
    lock.release()
    return run_id


def open_recording(
    engine: Engine, protocol: Protocol, code: str, number: int, steps: int, *,
    failure_at: int | None = None, pause_at: int | None = None,
) -> tuple[int, RunLock]:  # fmt: skip
    """Session ``number`` of ``code`` with ``steps`` ticks, still running: its run's id and the
    runner's lock, held (so no one marks it interrupted) until the caller releases it."""
    rate = protocol.study.control_rate_hz
    with transaction(engine) as s:
        run_id = start_session(s, protocol, s.get(Study, protocol.study.id), code, number,
                               "embedded", "alice").id  # fmt: skip
    lock = RunLock(engine, run_id)
    assert lock.acquire(), "the run's lock is held by another runner"
    track, s_m, events = rig_track(), 0.0, []
    with StepWriter(engine, run_id) as writer:
        for i in range(steps):
            t = i / rate
            failing = failure_at is not None and failure_at <= i < failure_at + 4
            writer.append(step_row(i, t, s_m, failing))
            if failure_at is not None and i == failure_at:
                events.append((t, "out_of_track", None))
            if failure_at is not None and i == failure_at + 3:
                events.append((t, "reset", None))
                s_m = max(0.0, s_m - RESET_BACK_M)
            before = s_m
            s_m += SPEED / rate
            if int(s_m // track.length) > int(before // track.length):
                events.append((t, "lap", track.length / SPEED))
    with transaction(engine) as s:
        record_events(s, run_id, events)
    if pause_at is not None:
        record_run_event(engine, protocol, code, number, "session_paused", "alice",
                         t=round(pause_at / rate, 2))  # fmt: skip
    return run_id, lock


def append_steps(engine: Engine, protocol: Protocol, run_id: int, start: int, count: int) -> None:
    """``count`` more ticks of a run still running, from tick ``start`` (as its runner would)."""
    rate = protocol.study.control_rate_hz
    with StepWriter(engine, run_id) as writer:
        for i in range(start, start + count):
            writer.append(step_row(i, i / rate, SPEED * i / rate, False))

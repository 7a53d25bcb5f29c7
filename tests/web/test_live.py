"""The live session host over a real SQLite file: start, telemetry, pause, resume, abort, close."""

from __future__ import annotations

import asyncio
import gc
import math
import os
import threading
import time
from pathlib import Path

import pytest
from sqlalchemy import func, select

from hcsf.context import AppContext, settings_from
from hcsf.errors import HcsfError
from hcsf.protocol import packaged_protocol_dir
from hcsf.rig import LiveInput
from hcsf.store import migrate
from hcsf.store.db import make_engine, read_only, transaction
from hcsf.store.models import AuditLog
from hcsf.store.participants import add_participant
from hcsf.store.session_models import SessionRun, Step
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import override
from hcsf.study.runtime import RELAY_PRIORITY, realtime_scheduling
from hcsf.web.live import LiveError, LiveHost, LiveOptions, frame_json

SCALE = 0.02  # session 1: 6 s of driving, session 2: 12 s


@pytest.fixture
def context(tmp_path: Path):
    """A migrated SQLite study with P001 (HCSF) and P002 (LRSF)."""
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    ctx = AppContext(settings_from(database_url=url, protocol_dir=packaged_protocol_dir()))
    migrate.upgrade(ctx.engine)
    with transaction(ctx.engine) as s:
        study = ensure_study(s, ctx.protocol, "t")
        for code, arm in (("P001", "hcsf"), ("P002", "lrsf")):
            add_participant(s, study.id, code, 3, "t")
            override(s, ctx.protocol, study, code, arm, "test fixture", "t")
    yield ctx
    ctx.close()


@pytest.fixture
def host(context):
    host = LiveHost(context, LiveOptions(minutes_scale=SCALE, countdown_s=0.0, seed=3))
    yield host
    host.close()


def _until(predicate, timeout: float = 90.0) -> None:
    """Wait for ``predicate`` (the first session start loads torch and the monitor: slow)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("timed out waiting")
        time.sleep(0.02)


def _realtime_granted() -> bool:
    with realtime_scheduling() as granted:
        return granted


def _steps(context, run_id: int) -> int:
    with read_only(make_engine(context.settings.url)) as s:
        return s.scalar(select(func.count()).where(Step.session_run_id == run_id))


def test_a_synthetic_session_runs_pauses_resumes_and_is_recorded(host, context):
    live = host.start("P001", 1, driver="synthetic", skill=3, actor="alice")
    assert live.input is None and live.condition == "unassisted"
    assert live.briefing.startswith("You will drive for 6 seconds. ")  # 5 min × SCALE, not five
    _until(lambda: (f := live.publisher.latest()) is not None and f.step >= 30)
    frame = live.publisher.latest()
    assert frame.value is not None and frame.wall_time > 0
    assert frame.im == pytest.approx(math.dist(frame.u_human, frame.u))  # the paper's I.M.
    plotted = frame_json(frame)
    assert {"speed", "margin", "value", "im", "intervened"} <= set(plotted)
    assert live.status == "running"

    host.pause("alice")
    assert live.status == "paused"
    _until(lambda: live.progress.status == "paused")  # the loop holds: its last tick ended
    held = live.publisher.published
    assert not live.control.wait_while_paused(0.4)  # nothing resumes it for 0.4 s...
    assert live.publisher.published == held  # ...and no tick runs meanwhile
    with pytest.raises(LiveError, match="paused already"):
        host.pause("alice")
    host.resume("alice")
    assert live.wait(60)
    assert live.status == "finished" and live.result.steps == 180
    assert _steps(context, live.result.run_id) == 180
    with read_only(make_engine(context.settings.url)) as s:
        run = s.get(SessionRun, live.result.run_id)
        actions = s.scalars(select(AuditLog.action).where(AuditLog.actor == "alice")).all()
    assert (run.status, run.duration_s) == ("completed", 6.0)
    assert {"live_session_start", "session_paused", "session_resumed"} <= set(actions)
    assert host.current() is live and host.running() is None


def test_a_second_session_or_one_out_of_order_is_refused(host, context):
    with pytest.raises(HcsfError, match="session 1"):
        host.start("P002", 2, driver="synthetic")  # session 1 not driven yet
    with pytest.raises(HcsfError):
        host.start("NOPE", 1, driver="synthetic")
    with pytest.raises(LiveError, match="driver"):
        host.start("P002", 1, driver="robot")  # type: ignore[arg-type]
    assert host.current() is None
    early = host.start("P001", 1, driver="synthetic")
    with pytest.raises(LiveError, match=r"is .* on the rig"):
        host.start("P002", 1, driver="synthetic")
    host.abort("alice")  # before the run opened: nothing driven, nothing stored
    assert early.wait(60) and early.status == "aborted" and early.result is None
    with read_only(make_engine(context.settings.url)) as s:
        assert s.scalars(select(SessionRun)).all() == []
    live = host.start("P001", 1, driver="synthetic")  # so it may start again
    _until(lambda: live.status == "running")
    host.abort("alice", "participant felt unwell")
    assert live.wait(30)
    assert live.status == "aborted" and live.message == "participant felt unwell"
    with read_only(make_engine(context.settings.url)) as s:
        runs = s.scalars(select(SessionRun)).all()
    assert [(r.session, r.status) for r in runs] == [(1, "aborted")]
    assert _steps(context, runs[0].id) == live.result.steps
    with pytest.raises(LiveError, match="nothing to abort"):
        host.abort("alice")


def test_a_person_drives_through_live_input_and_close_aborts_keeping_the_data(host, context):
    live = host.start("P002", 1, driver="person")
    assert isinstance(live.input, LiveInput)
    _until(lambda: live.status == "running")
    for _ in range(20):
        live.input.push([0.0, 1.0, -1.0])  # full throttle
        time.sleep(0.03)
    _until(lambda: live.publisher.latest().telemetry["controls"][1] > 0)  # the throttle applied
    host.close()
    assert live.status == "aborted" and host.stopped is live
    assert live.message == "stopped by the operator: the server was shut down"
    assert live.result.steps > 0 and _steps(context, live.result.run_id) == live.result.steps


def test_the_host_marks_a_run_interrupted_within_seconds_of_its_runners_death(context):
    """A run whose lock another (real) process holds is left alone while that process lives;
    once it is killed, the host's watch marks the run interrupted within its interval."""
    from hcsf.study.schedule import start_session
    from tests.store.test_run_lock import _holder

    with transaction(context.engine) as s:
        study = ensure_study(s, context.protocol, "t")
        run_id = start_session(s, context.protocol, study, "P001", 1, "embedded", "t").id
    runner = _holder(context.engine, run_id)
    host = LiveHost(context, LiveOptions(orphan_sweep_s=0.2))
    sweeps, sweep = threading.Semaphore(0), host.sweep

    def counted() -> list[int]:  # the host's own sweep, counted
        marked = sweep()
        sweeps.release()
        return marked

    host.sweep = counted  # type: ignore[method-assign]
    try:
        host.watch_orphans()
        assert all(sweeps.acquire(timeout=10) for _ in range(5))  # five sweeps, within 10 s each
        assert host.interrupted == []
        runner.kill()
        runner.wait()
        killed = time.monotonic()
        _until(lambda: host.interrupted == [run_id], timeout=10)
        assert time.monotonic() - killed < 1.0
    finally:
        runner.kill()
        host.close()
    with read_only(context.engine) as s:
        assert s.get(SessionRun, run_id).status == "interrupted"
        stop = s.scalars(select(AuditLog).where(AuditLog.action == "session_stop")).one()
    assert stop.actor == "hcsf serve" and stop.detail["status"] == "interrupted"
    assert not host._watch.is_alive()  # close() ended the watch


def test_a_sessions_start_never_stops_the_server_to_collect_its_whole_heap(host, context):
    """The runner's one full collection before the countdown scans only what the session
    allocated, never the web app's long-lived heap: a collection of that heap holds the
    interpreter lock for seconds, the drive view hears nothing, calls its link lost and the
    session is paused in its countdown, never to run (issue 15). The second session on the
    host too, whose heap holds what the first one left."""
    seen: list[tuple[int, int]] = []  # (objects scanned, objects frozen) per full collection

    def watch(phase: str, info: dict) -> None:
        live_thread = threading.current_thread().name.startswith("hcsf-live-")
        if phase == "start" and info["generation"] == 2 and live_thread:
            seen.append((len(gc.get_objects()), gc.get_freeze_count()))

    gc.callbacks.append(watch)
    try:
        for code in ("P001", "P002"):
            live = host.start(code, 1, driver="person", actor="alice")
            _until(lambda: live.status == "running")  # noqa: B023 - awaited in the loop
            host.abort("alice", "test over")
            assert live.wait(30) and live.status == "aborted"
    finally:
        gc.callbacks.remove(watch)
    assert len(seen) >= 2  # at least the runner's own, once per session
    for scanned, frozen in seen:
        assert scanned < frozen / 10, (
            f"a full collection scanned {scanned} objects ({frozen} frozen)"
        )


@pytest.mark.skipif(
    not hasattr(os, "sched_setscheduler") or os.geteuid() != 0 or not _realtime_granted(),
    reason="real-time scheduling needs root with CAP_SYS_NICE on Linux (a container may drop it)",
)
def test_a_session_runs_its_loop_and_the_servers_thread_real_time_and_nothing_after(host, context):
    """The server's event loop puts its own thread under real-time scheduling (a callback the
    session asks it to run) and gives it back the same way: no thread sets another's policy."""
    loop = asyncio.new_event_loop()
    server = threading.Thread(target=loop.run_forever)  # stands for the web server's loop
    server.start()
    host.server_loop = loop
    born: list[threading.Thread] = []
    done = threading.Event()

    def spawn() -> None:  # on the loop's thread, while real-time: the child inherits it
        child = threading.Thread(target=done.wait)
        child.start()
        born.append(child)

    try:
        live = host.start("P001", 1, driver="synthetic", actor="alice")
        _until(lambda: live.status == "running")
        assert os.sched_getscheduler(live._thread.native_id) == os.SCHED_FIFO  # the loop
        assert os.sched_getscheduler(server.native_id) == os.SCHED_FIFO  # the relay
        assert os.sched_getparam(server.native_id).sched_priority == RELAY_PRIORITY
        loop.call_soon_threadsafe(spawn)
        _until(lambda: born)
        assert os.sched_getscheduler(born[0].native_id) == os.SCHED_FIFO
        host.abort("alice")
        assert live.wait(30)
        _until(lambda: os.sched_getscheduler(server.native_id) == os.SCHED_OTHER)
        assert os.sched_getscheduler(born[0].native_id) == os.SCHED_OTHER  # reset, not kept
    finally:
        done.set()
        loop.call_soon_threadsafe(loop.stop)
        server.join(10)
        loop.close()
    with read_only(make_engine(context.settings.url)) as s:
        rows = {a.action: a.detail for a in s.scalars(select(AuditLog))}
    assert rows["live_session_start"]["server_realtime"] is True
    assert rows["session_clock_start"]["realtime"] is True

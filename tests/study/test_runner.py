"""The session runner: refusals before the rig moves, whole protocols on the virtual clock, the
same data for the same seed, a killed runner found interrupted, pauses, aborts, a silent rig."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import func, select

from hcsf.errors import HcsfError
from hcsf.rig import EmbeddedRig, SyntheticInput
from hcsf.safety.filters import UnassistedFilter, make_filter
from hcsf.safety.loading import load_monitor
from hcsf.store import migrate
from hcsf.store.db import make_engine, read_only, transaction
from hcsf.store.models import AuditLog
from hcsf.store.participants import add_participant
from hcsf.store.session_models import Event, SessionRun, Step
from hcsf.store.step_columns import NAMES
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import override
from hcsf.study.clock import VirtualClock, WallClock
from hcsf.study.control import SessionControl
from hcsf.study.runner import decide_safely, run_session
from hcsf.study.starts import check_can_start
from hcsf.study.telemetry import Publisher
from tests.waits import wait_until

SCALE = 0.02  # 6, 12 and 6 s of the protocol's 5, 10 and 5 minutes


@pytest.fixture(scope="module")
def monitor():
    return load_monitor()


def _people(engine, protocol) -> str:
    """P001 and P003 in HCSF, P004 in LRSF, P002 registered but not assigned."""
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "t")
        for code, skill, arm in (("P001", 3, "hcsf"), ("P002", 2, None), ("P003", 3, "hcsf"),
                                 ("P004", 2, "lrsf")):  # fmt: skip
            add_participant(s, study.id, code, skill, "t")
            if arm:
                override(s, protocol, study, code, arm, "test fixture", "t")
        return study.id


@pytest.fixture
def people(engine, protocol) -> str:
    return _people(engine, protocol)


@pytest.fixture
def sqlite_engine(sqlite_url, protocol):
    eng = make_engine(sqlite_url)
    migrate.upgrade(eng)
    _people(eng, protocol)
    yield eng
    eng.dispose()


class CountingRig(EmbeddedRig):
    """The embedded rig, counting every call the runner makes to it."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.calls = 0

    def observe(self):
        self.calls += 1
        return super().observe()

    def apply(self, action) -> None:
        self.calls += 1
        super().apply(action)


def _drive(engine, protocol, monitor, code, number, *, seed=1, scale=SCALE, rig=None, **kw):
    rig = rig or EmbeddedRig(seed=seed)
    source = SyntheticInput.of_skill(rig, 3, session=number - 1, seed=seed)
    return run_session(engine, protocol, code, number, rig=rig, source=source,
                       clock=kw.pop("clock", VirtualClock()), monitor=monitor, actor="op",
                       minutes_scale=scale, **kw)  # fmt: skip


def _steps(engine, run_id) -> list[dict]:
    with read_only(engine) as s:
        rows = s.execute(
            select(*(Step.__table__.c[n] for n in NAMES))
            .where(Step.session_run_id == run_id)
            .order_by(Step.step)
        ).all()
    return [dict(zip(NAMES, r, strict=True)) for r in rows]


def _run(engine, run_id) -> SessionRun:
    with read_only(engine) as s:
        return s.get(SessionRun, run_id)


@pytest.mark.parametrize(
    ("code", "number", "message"),
    [
        ("P009", 1, "no participant 'P009'"),
        ("P002", 1, "'P002' has no group yet"),
        ("P001", 2, "session 2 of 'P001' comes after session 1, not yet driven"),
        ("P001", 4, "unknown session 4"),
    ],
)
def test_refusals_come_before_the_rig_is_touched_and_write_nothing(
    engine, protocol, people, monitor, code, number, message
):
    rig = CountingRig(seed=0)
    before = _counts(engine)
    with pytest.raises(HcsfError, match=message):
        _drive(engine, protocol, monitor, code, number, rig=rig)
    with pytest.raises(HcsfError, match=message):
        check_can_start(engine, protocol, code, number)
    assert rig.calls == 0
    assert _counts(engine) == before


def _counts(engine) -> tuple[int, int]:
    with read_only(engine) as s:
        return s.scalar(select(func.count()).select_from(SessionRun)), s.scalar(
            select(func.count()).select_from(AuditLog)
        )


def test_a_session_is_driven_once(engine, protocol, people, monitor):
    first = _drive(engine, protocol, monitor, "P001", 1, scale=0.005)
    assert first.status == "completed"
    rig = CountingRig(seed=0)
    with pytest.raises(
        HcsfError, match="already started \\(completed\\); a session is never re-run"
    ):
        _drive(engine, protocol, monitor, "P001", 1, rig=rig)
    assert rig.calls == 0


def test_the_progress_says_running_at_the_first_tick_then_once_a_second(
    sqlite_engine, protocol, monitor
):
    # a view (the drive page, the dashboard) must never take the first second for the countdown
    reports = []
    r = _drive(sqlite_engine, protocol, monitor, "P003", 1, scale=0.01, progress=reports.append)
    assert r.status == "completed"
    running = [p for p in reports if p.status == "running"]
    assert running[0].t == 0.0
    assert [p.t for p in running[1:4]] == [1.0, 2.0, 3.0]
    assert reports[-1].status == "completed"


def test_a_whole_protocol_records_every_tick_with_every_decision_field(
    sqlite_engine, protocol, monitor
):
    engine = sqlite_engine
    results = [_drive(engine, protocol, monitor, "P001", n, seed=n) for n in (1, 2, 3)]
    assert [r.status for r in results] == ["completed"] * 3
    assert [r.condition for r in results] == ["unassisted", "hcsf", "unassisted"]
    assert [r.steps for r in results] == [180, 360, 180]  # 30 Hz x 6, 12, 6 s
    for r in results:
        rows = _steps(engine, r.run_id)
        assert [row["step"] for row in rows] == list(range(r.steps))
        assert [row["t"] for row in rows] == pytest.approx(np.arange(r.steps) / 30)
        assert all(row["q_human"] is not None and row["v"] is not None for row in rows)
        assert all(row["latency_ms"] > 0 and row["fault"] is None for row in rows)
        run = _run(engine, r.run_id)
        assert (run.status, run.duration_s, run.rig) == ("completed", r.steps / 30, "embedded")
    assisted = _steps(engine, results[1].run_id)
    assert all(row["candidate_index"] is not None for row in assisted)
    assert all(row["constraint_met"] is not None for row in assisted)
    assert sum(row["intervened"] for row in assisted) == results[1].interventions
    unassisted = _steps(engine, results[0].run_id)
    assert all(row["candidate_index"] is None and not row["intervened"] for row in unassisted)
    with read_only(engine) as s:
        clock_rows = s.scalars(
            select(AuditLog).where(AuditLog.action == "session_clock_start")
        ).all()
    assert [a.detail["clock"] for a in clock_rows] == ["virtual"] * 3
    assert [a.detail["countdown_s"] for a in clock_rows] == [0.0] * 3


@pytest.mark.slow
def test_the_protocols_real_durations_give_9000_18000_9000_steps(sqlite_engine, protocol, monitor):
    steps = [
        _drive(sqlite_engine, protocol, monitor, "P001", n, scale=1.0).steps for n in (1, 2, 3)
    ]
    assert steps == [9000, 18000, 9000]


def test_the_same_seed_records_the_same_data_on_the_virtual_clock(sqlite_engine, protocol, monitor):
    """Everything but the decision latency (a measurement of the computer) is identical."""
    a = _drive(sqlite_engine, protocol, monitor, "P001", 1, seed=7, scale=0.05)
    b = _drive(sqlite_engine, protocol, monitor, "P003", 1, seed=7, scale=0.05)
    rows_a, rows_b = _steps(sqlite_engine, a.run_id), _steps(sqlite_engine, b.run_id)
    assert len(rows_a) == len(rows_b) == 450
    strip = lambda rows: [{k: v for k, v in r.items() if k != "latency_ms"} for r in rows]  # noqa: E731
    assert strip(rows_a) == strip(rows_b)
    with read_only(sqlite_engine) as s:
        events = [
            s.execute(
                select(Event.t, Event.kind, Event.value)
                .where(Event.session_run_id == run)
                .order_by(Event.id)
            ).all()
            for run in (a.run_id, b.run_id)
        ]
    assert events[0] == events[1]
    assert (a.laps, a.failures, a.resets) == (b.laps, b.failures, b.resets)


def test_failures_become_events_and_resets(sqlite_engine, protocol, monitor):
    """This skill-2 driver (seed 0) leaves the track in its first 30 s: an event and a reset."""
    rig = EmbeddedRig(seed=0)
    source = SyntheticInput.of_skill(rig, 2, session=0, seed=0)
    r = run_session(sqlite_engine, protocol, "P004", 1, rig=rig, source=source,
                    clock=VirtualClock(), monitor=monitor, actor="op", minutes_scale=0.1)  # fmt: skip
    with read_only(sqlite_engine) as s:
        kinds = s.scalars(
            select(Event.kind).where(Event.session_run_id == r.run_id).order_by(Event.id)
        ).all()
    assert r.failures >= 1
    assert kinds.count("reset") == r.resets >= r.failures
    assert kinds.count("collision") + kinds.count("out_of_track") == r.failures
    assert kinds.count("lap") == r.laps
    assert r.steps == 900  # failures reset the car; the session still lasts its time


def test_pause_and_abort_from_another_thread(sqlite_engine, protocol, monitor):
    control, frames, held = SessionControl(), Publisher(), threading.Event()
    seen: dict[str, int] = {}

    def on_progress(p) -> None:  # the runner's own report: "paused" once its loop holds
        if p.status == "paused":
            held.set()

    def experimenter() -> None:
        wait_until(lambda: (f := frames.latest()) is not None and f.step >= 100, 60)
        control.pause()
        assert held.wait(30)  # the tick in progress has ended
        seen["paused_at"] = frames.published
        assert not control.wait_while_paused(0.4)  # paused for 0.4 s: nothing resumes it
        seen["after_pause"] = frames.published
        control.resume()
        wait_until(lambda: frames.latest().step >= 300, 60)
        control.abort()

    thread = threading.Thread(target=experimenter)
    thread.start()
    r = _drive(sqlite_engine, protocol, monitor, "P001", 1, scale=1.0, control=control,
               publish=frames, progress=on_progress)  # fmt: skip
    thread.join()
    assert seen["paused_at"] == seen["after_pause"]  # no tick while paused
    assert r.status == "aborted" and 300 <= r.steps < 9000
    assert len(_steps(sqlite_engine, r.run_id)) == r.steps  # the data is kept
    run = _run(sqlite_engine, r.run_id)
    assert (run.status, run.duration_s) == ("aborted", r.steps / 30)
    assert r.pauses == 1


@pytest.fixture
def protocol_25hz(protocol_dir):
    """The packaged protocol at the plugin's default 25 Hz (as a lab sets it for the game)."""
    from hcsf.protocol import load_protocol

    path = protocol_dir / "protocol.toml"
    path.write_text(path.read_text().replace("control_rate_hz = 30", "control_rate_hz = 25"))
    return load_protocol(protocol_dir)


def test_a_protocol_at_another_rate_than_the_plugin_is_refused_before_the_countdown(
    sqlite_engine, protocol, monitor, tmp_path
):
    from hcsf.rig import AssettoCorsaRig
    from hcsf.sim.track_io import default_circuit
    from tests.rig.ac_plugin import PluginProcess

    plugin = PluginProcess(tmp_path / "plugin")
    plugin.start()
    rig = AssettoCorsaRig(plugin.config(), track=default_circuit())
    progress, before = [], _counts(sqlite_engine)
    try:
        source = SyntheticInput.of_skill(rig, 3, session=0, seed=0)
        with pytest.raises(HcsfError) as refused:
            run_session(sqlite_engine, protocol, "P001", 1, rig=rig, source=source,
                        clock=WallClock(30), monitor=monitor, actor="op", countdown_s=5.0,
                        progress=progress.append)  # fmt: skip
    finally:
        rig.close()
        plugin.kill()
    line = str(refused.value)
    assert "\n" not in line and progress == []  # one line, before any countdown
    assert "the rig runs at 25 Hz (the plugin's ego_sampling_freq" in line
    assert "the protocol at 30 Hz (study.control_rate_hz, protocol.toml)" in line
    assert _counts(sqlite_engine) == before  # nothing written


@pytest.mark.slow
def test_a_plugin_killed_mid_session_pauses_it_with_its_data_and_it_resumes_by_itself(
    protocol_25hz, sqlite_url, monitor, tmp_path
):
    from hcsf.rig import AssettoCorsaRig
    from hcsf.sim.track_io import default_circuit
    from tests.rig.ac_plugin import PluginProcess
    from tests.rig.conftest import on_ring

    engine = make_engine(sqlite_url)
    migrate.upgrade(engine)
    _people(engine, protocol_25hz)
    ring = default_circuit()
    plugin = PluginProcess(tmp_path / "plugin", ego=on_ring(ring, speed=15.0))
    plugin.start()
    rig = AssettoCorsaRig(plugin.config(), track=ring)
    control, frames = SessionControl(), Publisher()
    seen: dict[str, object] = {}

    def stored() -> int:
        with read_only(engine) as s:
            return s.scalar(select(func.count()).select_from(Step))

    def plugin_crashes_and_comes_back() -> None:
        wait_until(lambda: (f := frames.latest()) is not None and f.step >= 30, 60)
        plugin.kill()
        wait_until(lambda: control.paused, 30, "the killed plugin to pause the session")
        seen["message"], seen["by"] = control.message, control.paused_by
        # the writer hands over what it holds while the session is paused
        wait_until(lambda: stored() == frames.published, 30, "every tick so far stored")
        seen["stored"] = stored()
        with read_only(engine) as s:
            seen["status"] = s.scalar(select(SessionRun.status))
        seen["published"] = frames.published
        plugin.start()  # nobody presses resume: the session goes on once the plugin answers

    thread = threading.Thread(target=plugin_crashes_and_comes_back)
    thread.start()
    try:
        source = SyntheticInput.of_skill(rig, 3, session=0, seed=0)
        r = run_session(engine, protocol_25hz, "P001", 1, rig=rig, source=source,
                        clock=WallClock(25), monitor=monitor, actor="op", minutes_scale=0.02,
                        control=control, publish=frames, countdown_s=0.0)  # fmt: skip
    finally:
        thread.join(30)
        rig.close()
        plugin.kill()
    assert "rig not responding" in seen["message"] and "data so far is kept" in seen["message"]
    assert "resumes when the rig answers again" in seen["message"]
    assert seen["by"] == "rig" and seen["status"] == "running"
    assert seen["stored"] == seen["published"]  # every tick before the crash is stored, whole
    assert r.status == "completed" and r.steps == 150 and r.pauses == 1
    assert [row["step"] for row in _steps(engine, r.run_id)] == list(range(150))
    assert rig.counters.resumes == 1
    engine.dispose()


CHILD = """
import sys
from hcsf.protocol import load_protocol, packaged_protocol_dir
from hcsf.rig import EmbeddedRig, SyntheticInput
from hcsf.safety.loading import load_monitor
from hcsf.store.db import make_engine
from hcsf.study.clock import WallClock
from hcsf.study.runner import run_session

ticks = open(sys.argv[2], "w", buffering=1)
rig = EmbeddedRig(seed=1)
run_session(make_engine(sys.argv[1]), load_protocol(packaged_protocol_dir()), "P001", 1,
            rig=rig, source=SyntheticInput.of_skill(rig, 3, seed=1), clock=WallClock(30),
            monitor=load_monitor(), actor="child", countdown_s=0.0,
            publish=lambda frame: ticks.write(f"{frame.step}\\n"))
"""


def test_a_killed_runner_leaves_its_run_interrupted_at_the_next_start(
    engine, protocol, people, monitor, tmp_path: Path
):
    """A real process killed with SIGKILL mid-session: at the next start its run is found,
    marked interrupted with its steps intact, and at most the last second of ticks is lost."""
    url = engine.url.render_as_string(hide_password=False)
    ticks = tmp_path / "ticks"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    child = subprocess.Popen([sys.executable, "-c", textwrap.dedent(CHILD), url, str(ticks)],
                             env=env, stderr=subprocess.PIPE)  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and child.poll() is None:
        if ticks.exists() and len(ticks.read_text().split()) >= 90:  # 3 s driven
            break
        time.sleep(0.1)
    assert child.poll() is None, child.stderr.read().decode()
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    last = int(ticks.read_text().split()[-1])
    with read_only(engine) as s:
        run_id = s.scalar(select(SessionRun.id))  # the child's run, the only one
    assert _run(engine, run_id).status == "running"  # nobody closed it
    recorded = len(_steps(engine, run_id))
    assert last + 1 - recorded <= 30, f"lost {last + 1 - recorded} ticks"
    r = _drive(engine, protocol, monitor, "P001", 2, scale=0.005)  # the next start: session 2
    assert r.status == "completed"  # session 1 was found interrupted first, so it counts driven
    run = _run(engine, run_id)
    assert run.status == "interrupted"
    assert run.duration_s == pytest.approx(recorded / 30)
    assert [row["step"] for row in _steps(engine, run_id)] == list(range(recorded))  # intact
    with read_only(engine) as s:
        stop = s.scalars(select(AuditLog).where(AuditLog.action == "session_stop")).first()
    assert stop.detail["status"] == "interrupted"


def test_a_live_runner_is_never_marked_interrupted(sqlite_engine, protocol, monitor):
    """While one runner drives P001, another start (P003) leaves P001's run running."""
    control, frames = SessionControl(), Publisher()
    results = {}

    def first() -> None:
        results["P001"] = _drive(sqlite_engine, protocol, monitor, "P001", 1, scale=1.0,
                                 control=control, publish=frames)  # fmt: skip

    thread = threading.Thread(target=first)
    thread.start()
    wait_until(lambda: frames.latest() is not None, 60, "the first session's first frame")
    other = _drive(sqlite_engine, protocol, monitor, "P003", 1, scale=0.005)
    with read_only(sqlite_engine) as s:
        statuses = dict(s.execute(select(SessionRun.id, SessionRun.status)).all())
    assert statuses == {1: "running", 2: "completed"}  # P001 still driving, untouched
    control.abort()
    thread.join()
    assert other.status == "completed" and results["P001"].status == "aborted"


def test_a_filter_that_fails_takes_the_safe_path_recorded_as_such(monitor):
    obs = np.zeros(133, dtype=np.float32)
    u_human = np.array([0.1, 0.2, -1.0])

    class Raising(UnassistedFilter):
        def _decide(self, obs, u_human):
            raise RuntimeError("a bug")

    class NonFinite(UnassistedFilter):
        def _decide(self, obs, u_human):
            return dict(u=np.array([np.nan, 0, 0], dtype=np.float32), intervened=False,
                        q_human=None, v=None, lam=0.0, candidate_index=None,
                        constraint_met=None)  # fmt: skip

    for bad, fault in ((Raising(monitor), "filter raised RuntimeError: a bug"),
                       (NonFinite(monitor), "not a finite input")):  # fmt: skip
        d = decide_safely(bad, obs, u_human)
        assert fault in d.fault
        assert np.isfinite(d.u).all() and d.intervened
    good = decide_safely(make_filter("hcsf", monitor), obs, u_human)
    assert good.fault is None


def _page_limited(url: str, spare_pages: int):
    """An engine whose every connection may grow the database by only ``spare_pages`` pages
    (SQLite's ``PRAGMA max_page_count``): a real SQLITE_FULL, "database or disk is full"."""
    from sqlalchemy import event

    with make_engine(url).connect() as conn:
        pages = conn.exec_driver_sql("PRAGMA page_count").scalar()
    engine = make_engine(url)
    event.listen(engine, "connect",
                 lambda dbapi, _: dbapi.execute(f"PRAGMA max_page_count={pages + spare_pages}"))  # fmt: skip
    return engine


def test_a_full_database_mid_session_closes_the_run_aborted_keeping_every_step(
    sqlite_engine, sqlite_url, protocol, monitor
):
    """The disk (here SQLite's page limit) fills while the session records: the loop stops, the
    run is closed as aborted at once with the writer's message naming the file, and every step
    committed before the failure is kept, contiguous; the database stays sound."""
    full = _page_limited(sqlite_url, 40)  # about a thousand steps of a 9,000-step session
    try:
        r = _drive(full, protocol, monitor, "P001", 1, scale=1.0)
    finally:
        full.dispose()
    db = sqlite_url.removeprefix("sqlite:///")
    assert r.status == "aborted"
    assert r.message == f"recording failed: database {db}: database or disk is full"
    assert 0 < r.steps < 9000 and r.duration_s == pytest.approx(r.steps / 30)
    assert [row["step"] for row in _steps(sqlite_engine, r.run_id)] == list(range(r.steps))
    run = _run(sqlite_engine, r.run_id)
    assert run.status == "aborted" and run.duration_s == pytest.approx(r.steps / 30)
    with read_only(sqlite_engine) as s:
        stop = s.scalars(select(AuditLog).where(AuditLog.action == "session_stop")).one()
        assert s.connection().exec_driver_sql("PRAGMA integrity_check").scalar() == "ok"
    assert stop.detail["status"] == "aborted" and stop.detail["reason"] == r.message
    assert not Path(f"{db}.run-{r.run_id}.lock").exists()  # the lock and its reserve are gone


def test_a_run_whose_close_keeps_failing_says_what_is_kept_and_is_found_later(
    sqlite_engine, sqlite_url, protocol, monitor, monkeypatch
):
    """When even the closing write fails (here SQLite refuses it through a trigger), the error
    says how many steps are kept and what becomes of the run; its lock is let go, so the next
    sweep marks it interrupted with those steps."""
    from hcsf.store.run_lock import sweep_orphans
    from hcsf.study import runner

    monkeypatch.setattr(runner, "CLOSE_RETRY_S", 0.6)
    with sqlite_engine.begin() as conn:
        conn.exec_driver_sql(
            "CREATE TRIGGER refuse_close BEFORE UPDATE OF status ON session_run "
            "BEGIN SELECT RAISE(FAIL, 'the disk went away'); END"
        )
    with pytest.raises(runner.RunCloseError) as refused:
        _drive(sqlite_engine, protocol, monitor, "P001", 1, scale=0.005)
    message = str(refused.value)
    assert message.startswith("session run 1 could not be closed as completed: ")
    assert "the disk went away" in message
    assert message.endswith(
        "the 45 steps recorded before are kept, and the run stays running until `hcsf serve` "
        "or the next session start marks it interrupted"
    )
    assert _run(sqlite_engine, 1).status == "running"
    with sqlite_engine.begin() as conn:
        conn.exec_driver_sql("DROP TRIGGER refuse_close")
    assert sweep_orphans(sqlite_engine, protocol.study.id, "op", 30) == [1]
    assert _run(sqlite_engine, 1).status == "interrupted" and len(_steps(sqlite_engine, 1)) == 45


def test_a_stop_before_the_run_is_opened_records_nothing(sqlite_engine, protocol, monitor):
    control = SessionControl()
    control.abort("stopped by the operator (SIGTERM)")
    with pytest.raises(HcsfError, match=r"session 1 of P001 was not started: stopped by the "
                                        r"operator \(SIGTERM\); nothing was recorded"):  # fmt: skip
        _drive(sqlite_engine, protocol, monitor, "P001", 1, control=control)
    with read_only(sqlite_engine) as s:
        assert s.scalar(select(func.count()).select_from(SessionRun)) == 0


class PrivateServer:
    """A PostgreSQL cluster of this test's own, to stop and start, in a folder that the
    `postgres` user of tests/conftest.py's server may enter (as root the server runs as it)."""

    def __init__(self) -> None:
        import pwd
        import tempfile

        from tests.conftest import PG_BIN, _free_port

        self.user = "postgres" if os.getuid() == 0 else None
        self.root = Path(tempfile.mkdtemp(prefix="hcsf-pg-lost-"))
        if self.user:
            os.chown(self.root, pwd.getpwnam(self.user).pw_uid, -1)
        self.bin, self.data, self.port = PG_BIN, self.root / "data", _free_port()
        self._pg("initdb", "-A", "trust", "-U", "postgres", "-D", str(self.data))
        self.start()
        self.url = f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/postgres"

    def _pg(self, tool: str, *args: str) -> None:
        cmd = [str(self.bin / tool), *args]
        if self.user:
            cmd = ["runuser", "-u", self.user, "--", *cmd]
        subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=120)

    def start(self) -> None:
        options = f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 -c fsync=off"
        self._pg("pg_ctl", "-D", str(self.data), "-o", options, "-l", str(self.root / "log"),
                 "-w", "start")  # fmt: skip

    def stop(self, mode: str = "immediate") -> None:
        """`immediate`: the server goes away at once, as a crashed or unplugged one does."""
        self._pg("pg_ctl", "-D", str(self.data), "-m", mode, "-w", "stop")

    def remove(self) -> None:
        import shutil

        shutil.rmtree(self.root, ignore_errors=True)


@pytest.mark.slow
def test_a_database_lost_mid_session_and_back_closes_the_run_aborted(
    postgres_server, protocol, monitor
):
    """PostgreSQL stopped mid-session (an immediate shutdown: a crashed server) and started
    again a second later: the writer's failure names the URL, the close is retried until the
    server is back, and the run reads aborted with every step stored before the loss."""
    server = PrivateServer()  # postgres_server: the `postgres` user and the binaries exist
    try:
        engine = make_engine(server.url)
        migrate.upgrade(engine)
        _people(engine, protocol)
        results = {}
        thread = threading.Thread(target=lambda: results.update(
            r=_drive(engine, protocol, monitor, "P001", 1, scale=2.0)))  # fmt: skip
        thread.start()
        watcher = make_engine(server.url)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            with read_only(watcher) as s:
                if s.scalar(select(func.count()).select_from(Step)) >= 300:
                    break
            time.sleep(0.02)
        watcher.dispose()
        server.stop()
        time.sleep(1.0)
        server.start()
        thread.join(120)
        r = results["r"]
        assert r.status == "aborted" and 300 <= r.steps < 18000
        shown = f"postgresql+psycopg://postgres@127.0.0.1:{server.port}/postgres"
        assert r.message.startswith(f"recording failed: database {shown}: "), r.message
        assert [row["step"] for row in _steps(engine, r.run_id)] == list(range(r.steps))
        run = _run(engine, r.run_id)
        assert run.status == "aborted" and run.duration_s == pytest.approx(r.steps / 30)
        engine.dispose()
    finally:
        server.stop("fast")
        server.remove()

"""The live session host: one session at a time on the served rig, driven in a background thread.

``LiveHost`` (held in ``app.state.live``) starts a participant's session with the served rig
(``LiveOptions.rig``: the embedded one, or Assetto Corsa through its plugin), the wall clock,
the protocol's condition and the packaged monitor, through the one session runner
(``hcsf.study.runner.run_session``); the web routes pause, resume and abort it through its
``SessionControl`` and read its telemetry from its ``Publisher``. The web app never reaches
into the loop: a person's device reaches it only through ``LiveSession.input`` (a ``LiveInput``,
the drive view's), or, with ``LiveOptions.wheel``, the session reads this PC's wheel itself
(``hcsf serve --rig assetto-corsa --input wheel``: the drive view is not needed).

Example::

    host = LiveHost(context, LiveOptions(minutes_scale=0.1, countdown_s=3))
    live = host.start("P001", 1, driver="synthetic", skill=3, actor="alice")
    live.publisher.latest()      # the newest telemetry Frame, or None during the countdown
    host.pause("alice"); host.resume("alice"); host.abort("alice", "participant felt unwell")
    host.close()                 # on shutdown: aborts a running session, its data kept

While the server runs, ``watch_orphans`` marks every run of the study left ``running`` by a
runner that died (a killed server, a killed ``hcsf session run``) as ``interrupted``: at once
when the server starts, then every ``LiveOptions.orphan_sweep_s`` seconds.
"""

from __future__ import annotations

import asyncio
import logging
import math
import secrets
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from hcsf.context import AppContext
from hcsf.errors import HcsfError
from hcsf.services.sessions import (
    StartCheck,
    check_start,
    record_run_event,
    run_checked,
    sweep_interrupted,
)
from hcsf.study.control import SessionControl
from hcsf.study.runtime import (
    RELAY_PRIORITY,
    HeapFreeze,
    RealtimeGrant,
    heap_frozen,
    this_thread_realtime,
)
from hcsf.study.telemetry import Frame, Publisher

if TYPE_CHECKING:  # the rig, the runner and the monitor load numba and torch: only when driving
    from hcsf.rig import AcConfig, InputSource, LiveInput, Rig
    from hcsf.rig.wheel import WheelInput
    from hcsf.safety.monitor import SafetyMonitor
    from hcsf.study.clock import WallClock
    from hcsf.study.runner import Progress, RunResult

DRIVERS = ("person", "synthetic")
STATUSES = ("countdown", "running", "paused", "finished", "aborted", "failed")
_ENDED = ("finished", "aborted", "failed")
CLOSE_WAIT_S = 15.0
"""How long shutdown waits for an aborted session to store its last steps and close its run."""
STOPPED = "stopped by the operator: the server was shut down"
"""Why a session still running when the server stops was aborted (its data is kept)."""
REALTIME_ASK_S = 2.0
"""How long a session waits for the server's event loop to answer its real-time request."""
SWEEPER = "hcsf serve"
"""The actor of the audit rows of runs the server finds without a runner."""

log = logging.getLogger(__name__)


class LiveError(HcsfError):
    """The live host cannot do what was asked (a second session, nothing to pause, bad options)."""


@dataclass(frozen=True)
class LiveOptions:
    """How the host runs sessions: the protocol's length × ``minutes_scale`` (1 in a study;
    shorter for a demo or a test), the countdown, the monitor file (default: the shipped one)
    and the seed of the embedded rig and a synthetic driver (default: a fresh one per session).
    """

    minutes_scale: float = 1.0
    countdown_s: float = 5.0
    monitor: Path | None = None
    seed: int | None = None
    warm_up: bool = False
    """Load the runner, the simulator and the monitor when the server starts (in a thread), so
    the first Start does not wait for them (``hcsf serve`` does; tests need not)."""
    orphan_sweep_s: float = 2.0
    """How often the server looks for runs whose runner died (and at its start); 0: never."""
    rig: str = "embedded"
    """The served rig: ``embedded`` or ``assetto-corsa`` (``hcsf serve --rig``)."""
    ac: AcConfig | None = None
    """Assetto Corsa: the plugin's host and ports (default ``AcConfig()``, this PC)."""
    ac_track: Path | None = None
    """Assetto Corsa: the track file (default: the track the plugin describes)."""
    wheel: str | None = None
    """``wheel`` or ``wheel:NAME``: a person's session reads this PC's wheel and pedals
    (calibrated, SDL2) instead of the drive view."""

    def __post_init__(self) -> None:
        from hcsf.web.rig_setup import check_rig_kind, wheel_name

        check_rig_kind(self.rig)
        if self.wheel is not None:
            wheel_name(self.wheel)
        if not (self.minutes_scale > 0 and math.isfinite(self.minutes_scale)):
            raise LiveError(f"minutes_scale must be a positive number, got {self.minutes_scale!r}")
        if not (self.countdown_s >= 0 and math.isfinite(self.countdown_s)):
            raise LiveError(f"countdown_s must be >= 0 s, got {self.countdown_s!r}")
        if not (self.orphan_sweep_s >= 0 and math.isfinite(self.orphan_sweep_s)):
            raise LiveError(f"orphan_sweep_s must be >= 0 s, got {self.orphan_sweep_s!r}")


@dataclass
class LiveSession:
    """One session started on the rig: its handles (control, publisher, input) and how it stands.

    ``status`` is one of ``STATUSES``: ``countdown`` (also while the rig and monitor are
    prepared), ``running``, ``paused``, then ``finished`` (every tick driven), ``aborted``
    (by the experimenter, or recording failed) or ``failed`` (it could not run: ``message``
    says why). ``result`` is the runner's ``RunResult`` once it ended.
    """

    code: str
    number: int
    condition: str
    driver: str
    control: SessionControl
    publisher: Publisher
    input: LiveInput | None
    briefing: str = ""
    duration_s: float = 0.0
    started_by: str = ""
    started_at: float = field(default_factory=time.time)
    result: RunResult | None = None
    progress: Progress | None = None
    run_id: int | None = None
    clock: WallClock | None = None
    """The session's wall clock once it is built (its ``lateness`` of every tick, for a benchmark)."""
    _ended: str | None = None
    _error: str = ""
    _thread: threading.Thread | None = None

    @property
    def status(self) -> str:
        if self._ended is not None:
            return self._ended
        if self.control.paused:
            return "paused"
        if self.progress is not None and self.progress.status in ("running", "completed", "paused"):
            return "running"  # "paused": the loop's last report, before the resume just made
        return "countdown"

    @property
    def message(self) -> str:
        """Why it is paused, aborted or failed; the countdown's seconds left; else ''."""
        if self._ended == "failed":
            return self._error
        if self.result is not None:
            return self.result.message
        if self.control.paused or self.control.aborted.is_set():
            return self.control.message
        if self.progress is not None and self.progress.status == "countdown":
            return f"starts in {self.progress.message} s"
        return "" if self.progress is not None else "preparing the rig"

    @property
    def active(self) -> bool:
        """Whether the session has not ended yet (its thread still drives or prepares)."""
        return self._ended is None

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the session ended (True) or ``timeout`` s passed (False)."""
        if self._thread is None:
            return True
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def state(self) -> dict[str, Any]:
        """How it stands, as plain JSON-ready values (the dashboard's status line)."""
        p = self.progress
        r = self.result
        return {
            "code": self.code,
            "number": self.number,
            "condition": self.condition,
            "driver": self.driver,
            "status": self.status,
            "message": self.message,
            "duration_s": self.duration_s,
            "t": p.t if p else 0.0,
            "time_left": p.time_left if p else self.duration_s,
            "laps": r.laps if r else (p.laps if p else 0),
            "failures": r.failures if r else (p.failures if p else 0),
            "interventions": r.interventions if r else (p.interventions if p else 0),
            "late_ticks": r.late_ticks if r else (p.late_ticks if p else 0),
            "steps": r.steps if r else None,
            "run_id": r.run_id if r else self.run_id,
        }

    def _progress(self, p: Progress) -> None:
        self.progress = p


class LiveHost:
    """The one session running on this server's rig, and the last one (kept for its result)."""

    def __init__(self, context: AppContext, options: LiveOptions | None = None) -> None:
        self.context = context
        self.options = options or LiveOptions()
        self._lock = threading.Lock()
        self._current: LiveSession | None = None
        self._monitors: dict[str, SafetyMonitor] = {}
        self._monitor_lock = threading.Lock()
        self.server_loop: asyncio.AbstractEventLoop | None = None
        """The web server's event loop (set by the app at its start): its thread is put under
        real-time scheduling while a session runs, as the loop is, by a callback on that loop
        (``hcsf.study.runtime``: a thread sets only its own policy)."""
        self.stop_reason = STOPPED
        """Why ``close`` aborts a running session (``hcsf serve`` names the signal)."""
        self.stopped: LiveSession | None = None
        """The session ``close`` aborted, if any (``hcsf serve`` reports it and exits 1)."""
        self.interrupted: list[int] = []
        """The runs ``watch_orphans`` marked interrupted, oldest first."""
        self._watch_stop = threading.Event()
        self._watch: threading.Thread | None = None

    def warm_up(self) -> threading.Thread:
        """Import the runner and the rig, load the monitor and step the simulator once (its
        kernels compiled or loaded from numba's cache) in a background thread, so that a
        session's start does none of it while a drive view waits on the server."""

        def load() -> None:
            from hcsf.rig import EmbeddedRig
            from hcsf.study import runner  # noqa: F401 - torch and the filters

            try:
                rig = EmbeddedRig(seed=1)
                try:
                    self._monitor(rig)
                    rig.apply([0.0, 0.0, 0.0])
                    rig.telemetry()
                finally:
                    rig.close()
            except Exception:  # the first start meets the same error and shows it
                pass

        thread = threading.Thread(target=load, name="hcsf-live-warm-up", daemon=True)
        thread.start()
        return thread

    def current(self) -> LiveSession | None:
        """The running session, or the last one (None before the first)."""
        return self._current

    def running(self) -> LiveSession | None:
        """The session that has not ended yet, if any."""
        live = self._current
        return live if live is not None and live.active else None

    def start(
        self,
        code: str,
        number: int,
        driver: Literal["person", "synthetic"] = "person",
        skill: int = 3,
        *,
        actor: str = "dashboard",
    ) -> LiveSession:
        """Start session ``number`` of ``code``; refused while one runs or when the store's
        rules refuse it (``check_start``: out of order, already driven, no group...).

        The rig and monitor are prepared and the session driven in a background thread;
        the call returns at once with the session in ``countdown``.
        """
        from hcsf.rig import LiveInput

        if driver not in DRIVERS:
            raise LiveError(f"driver must be one of {', '.join(DRIVERS)}, got {driver!r}")
        engine, protocol = self.context.ready_engine(), self.context.protocol
        scale = protocol.skill_scale
        if driver == "synthetic" and skill not in scale.values:
            raise LiveError(f"a synthetic driver's skill must be {scale.span()}, got {skill!r}")
        with self._lock:
            busy = self.running()
            if busy is not None:
                raise LiveError(
                    f"session {busy.number} of {busy.code} is {busy.status} on the rig; "
                    "abort it (or wait for its end) before starting another"
                )
            start = check_start(engine, protocol, code, number, actor)
            session = protocol.session(number)
            live = LiveSession(
                code=code,
                number=number,
                condition=start.condition,
                driver=driver,
                control=SessionControl(),
                publisher=Publisher(),
                input=LiveInput() if driver == "person" and self.options.wheel is None else None,
                briefing=session.briefing_for(self.options.minutes_scale),
                duration_s=session.duration_s * self.options.minutes_scale,
                started_by=actor,
            )
            # The server's long-lived heap is frozen from here until the session thread ends,
            # so that no collection before or during the session scans it (see _drive).
            hold = heap_frozen()
            live._thread = threading.Thread(
                target=self._drive, args=(live, start, skill, actor, hold),
                name=f"hcsf-live-{code}-{number}", daemon=True,
            )  # fmt: skip
            self._current = live
            try:
                live._thread.start()
            except BaseException:
                hold.release()
                raise
        return live

    def pause(self, actor: str = "dashboard") -> LiveSession:
        """Hold the running session after the current tick (audited)."""
        live = self._need_running("pause")
        if live.control.paused:
            raise LiveError(f"session {live.number} of {live.code} is paused already")
        live.control.pause(f"paused by {actor}")
        self._audit(live, "session_paused", actor)
        return live

    def resume(self, actor: str = "dashboard") -> LiveSession:
        """Go on driving a paused session (also one the rig paused, once it is back; audited)."""
        live = self._need_running("resume")
        if not live.control.paused:
            raise LiveError(f"session {live.number} of {live.code} is not paused")
        live.control.resume()
        self._audit(live, "session_resumed", actor)
        return live

    def abort(self, actor: str = "dashboard", message: str = "") -> LiveSession:
        """End the running session as ``aborted`` after the current tick; its data is kept."""
        live = self._need_running("abort")
        reason = message.strip()[:200] or f"aborted by {actor}"
        live.control.abort(reason)
        self._audit(live, "session_abort_requested", actor, reason=reason)
        return live

    def close(self) -> None:
        """On shutdown: stop watching for orphans, abort a running session ("stopped by the
        operator") and wait for it to store what it drove and close its run."""
        self._watch_stop.set()
        live = self.running()
        if live is not None:
            self.stopped = live
            live.control.abort(self.stop_reason)
            live.wait(CLOSE_WAIT_S)
        if self._watch is not None:
            self._watch.join(CLOSE_WAIT_S)  # a sweep in progress ends first

    # --- runs whose runner died --------------------------------------------------------------

    def watch_orphans(self) -> threading.Thread | None:
        """Sweep the study's runs left ``running`` by a dead runner now, and every
        ``orphan_sweep_s`` seconds in a background thread until ``close``."""
        interval = self.options.orphan_sweep_s
        if interval <= 0 or self._watch is not None:
            return self._watch
        self._watch = threading.Thread(target=self._watch_loop, args=(interval,),
                                       name="hcsf-orphan-watch", daemon=True)  # fmt: skip
        self._watch.start()
        return self._watch

    def sweep(self) -> list[int]:
        """Mark the study's runs whose runner died ``interrupted`` (audited); their ids."""
        engine = self.context.engine  # checked at the newest revision by the first sweep
        marked = sweep_interrupted(engine, self.context.protocol, SWEEPER)
        for run_id in marked:
            log.warning("session run %d had no runner any more: marked interrupted", run_id)
        self.interrupted.extend(marked)
        return marked

    def _watch_loop(self, interval: float) -> None:
        last_error = ""
        try:
            self.context.ready_engine()
        except Exception as exc:  # the pages say what is wrong with the database
            log.warning("not watching for interrupted runs: %s", exc)
            return
        while not self._watch_stop.is_set():
            try:
                self.sweep()
                last_error = ""
            except Exception as exc:  # a full disk, a database away: said once, tried again
                if str(exc) != last_error:
                    log.warning("looking for interrupted runs failed: %s", exc)
                last_error = str(exc)
            self._watch_stop.wait(interval)

    # --- the session thread ------------------------------------------------------------------

    def _drive(
        self, live: LiveSession, start: StartCheck, skill: int, actor: str, hold: HeapFreeze
    ) -> None:
        """Prepare the rig and monitor, then run the checked session to its end (in its own thread);
        ``hold`` (the heap frozen at the start) is released at the end, however it ends.

        The runner collects once before its countdown. In the web app the heap holds the
        modules, the monitor, the store and what every earlier session left, and one
        collection of it holds the interpreter lock for 1-3 s (2.7 s measured with the drive
        view rendering on 2 cores): the server's event loop stops, the drive view hears nothing
        for over its 2 s, calls the link lost, and the session is paused in its countdown. So
        the heap is frozen when the session starts and again, nested, once its rig is prepared:
        that collection scans only what the session allocated (milliseconds)."""
        from hcsf.rig import SyntheticInput
        from hcsf.study.clock import clock_for
        from hcsf.web.rig_setup import load_wheel, open_rig

        engine, protocol, options = self.context.ready_engine(), self.context.protocol, self.options
        rig: Rig | None = None
        wheel: WheelInput | None = None
        try:
            seed = options.seed
            if seed is None:
                seed = secrets.randbelow(2**31 - 1) + 1
            rig = open_rig(options.rig, seed, options.ac, options.ac_track)
            monitor = self._monitor(rig, protocol.condition(live.condition).filter)
            source: InputSource
            if live.input is not None:
                source = live.input
            elif live.driver == "person":  # LiveOptions.wheel: this PC's wheel, not the drive view
                assert options.wheel is not None
                source = wheel = load_wheel(self.context.settings.data_dir, options.wheel)
            else:
                source = SyntheticInput.of_skill(rig, skill, session=live.number - 1, seed=seed)
            if live.control.aborted.is_set():  # aborted while the rig was prepared
                live._error, live._ended = live.control.message, "aborted"
                return
            with self._server_realtime() as server_realtime, heap_frozen():
                self._audit(live, "live_session_start", actor, driver=live.driver,
                            skill=skill if live.driver == "synthetic" else None, seed=seed,
                            rig=options.rig, wheel=None if wheel is None else wheel.device.name,
                            minutes_scale=self.options.minutes_scale,
                            server_realtime=server_realtime)  # fmt: skip
                live.clock = clock_for(rig, protocol.study.control_rate_hz)
                result = run_checked(
                    engine, protocol, start, rig=rig, source=source,
                    clock=live.clock, monitor=monitor, actor=actor,
                    minutes_scale=self.options.minutes_scale, control=live.control,
                    publish=live.publisher, progress=live._progress,
                    countdown_s=self.options.countdown_s,
                )  # fmt: skip
            live.result, live.run_id = result, result.run_id
            live._ended = {"completed": "finished", "aborted": "aborted"}.get(
                result.status, "failed"
            )
            if live._ended == "failed":
                live._error = result.message or f"the run ended {result.status}"
        except Exception as exc:  # any failure is shown on the dashboard, never lost silently
            live._error = (
                f"{type(exc).__name__}: {exc}" if not isinstance(exc, HcsfError) else str(exc)
            )
            live._ended = "failed"
        finally:
            if rig is not None:
                rig.close()
            if wheel is not None:
                wheel.close()
            hold.release()  # also where the run never started: the heap goes back to the collector

    @contextmanager
    def _server_realtime(self) -> Iterator[bool]:
        """The server's event-loop thread real-time for a session, where allowed (and known):
        asked for by a callback on that loop, given back by another; yields whether granted.

        Shutdown aborts a session from the loop's own thread, so the end never waits for the
        loop: the give-back runs when the loop is free again."""
        loop = self.server_loop
        relay = _LoopRealtime()
        try:
            if loop is None:
                raise RuntimeError("no event loop")
            loop.call_soon_threadsafe(relay.take)
        except RuntimeError:  # unknown, or closed
            yield False
            return
        try:
            yield relay.wait_granted(REALTIME_ASK_S)
        finally:
            relay.cancel()
            with suppress(RuntimeError):  # the loop has closed: its thread ended with it
                loop.call_soon_threadsafe(relay.give_back)

    def _monitor(self, rig: Rig, kind: str = "none") -> SafetyMonitor | None:
        """The monitor for the rig's track, loaded once per server (a file read and checks);
        None for an unassisted session (``kind`` none) on a track without one, and an assisted
        one there refused in one line (``rig_setup.session_monitor``, as `session run` does)."""
        from hcsf.web.rig_setup import session_monitor

        track = rig.track  # type: ignore[attr-defined]
        with self._monitor_lock:
            if track.name not in self._monitors:
                monitor = session_monitor(self.options.monitor, track, kind)
                if monitor is None:
                    return None
                self._monitors[track.name] = monitor
            return self._monitors[track.name]

    # --- helpers ------------------------------------------------------------------------------

    def _need_running(self, what: str) -> LiveSession:
        live = self.running()
        if live is None:
            raise LiveError(f"no session is running on the rig: nothing to {what}")
        return live

    def _audit(self, live: LiveSession, action: str, actor: str, **detail: object) -> None:
        """An audit row naming the run (once it is open) and the session's time."""
        t = live.progress.t if live.progress else 0.0
        run_id = record_run_event(self.context.ready_engine(), self.context.protocol, live.code,
                                  live.number, action, actor, t=round(t, 2), **detail)  # fmt: skip
        live.run_id = live.run_id or run_id


class _LoopRealtime:
    """The event-loop thread's real-time grant for one session: taken and given back by
    callbacks on that thread, never set from another thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._grant: RealtimeGrant | None = None
        self._cancelled = False
        self._answered = threading.Event()

    def take(self) -> None:
        """On the loop's thread: ask for real-time scheduling, unless the session is over."""
        with self._lock:
            if not self._cancelled:
                self._grant = this_thread_realtime(RELAY_PRIORITY)
        self._answered.set()

    def wait_granted(self, timeout: float) -> bool:
        """Whether the loop's thread was granted real-time scheduling (False: not in time)."""
        return self._answered.wait(timeout) and self._grant is not None

    def cancel(self) -> None:
        """The session is over: a ``take`` that has not run yet asks for nothing."""
        with self._lock:
            self._cancelled = True

    def give_back(self) -> None:
        """On the loop's thread: its old policy back (nothing if never granted)."""
        with self._lock:
            grant, self._grant = self._grant, None
        if grant is not None:
            grant.restore()


def frame_json(frame: Frame) -> dict[str, Any]:
    """The values of a frame the dashboard plots, JSON-ready (a non-finite number is None)."""
    tel = frame.telemetry
    return {
        "step": frame.step,
        "t": round(frame.t, 4),
        "time_left": round(frame.time_left, 3),
        "speed": _finite(tel.get("speed")),
        "margin": _finite(tel.get("margin")),
        "value": _finite(frame.value),
        "im": _finite(frame.im),
        "intervened": frame.intervened,
        "interventions": frame.interventions,
        "laps": frame.laps,
        "failures": frame.failures,
        "u_human": [_finite(v) for v in frame.u_human],
        "u": [_finite(v) for v in frame.u],
        "wall_time": frame.wall_time,
    }


def _finite(value: float | None) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return round(float(value), 5)

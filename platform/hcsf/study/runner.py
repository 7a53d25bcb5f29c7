"""The session runner: session N of a participant, at the protocol's rate, for the protocol's time.

One loop for live and simulated sessions (only the clock and the input source differ)::

    state    = rig.observe()
    u_human  = increment_from_absolute(source.read(), state.controls)
    decision = filter.decide_or_fallback(state.obs, u_human)   # the condition's filter
    rig.apply(decision.u); state = rig.observe()
    writer.step(step_row(decision, tick))                      # background writer, ≤ 1 s batches
    publish(frame)                                             # dashboard, drive view

The run is opened through ``hcsf.study.schedule.start_session`` (which refuses a session out
of order, a second time, for an unknown or unassigned participant) before the rig is touched,
and closed as ``completed``, ``aborted`` or ``interrupted``. While it runs the process holds the
run's lock (``hcsf.store.run_lock``): a runner that dies leaves a ``running`` run whose lock is
free, and the next start (or ``hcsf serve``, within seconds) marks it ``interrupted``, keeping
its steps. A writer that fails (a full disk, a lost database) stops the loop and the run is
closed as ``aborted`` with the writer's message, using the run's closing reserve where the
disk is full. See docs/sessions.md.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import asdict, dataclass

import numpy as np
from sqlalchemy import Engine

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol
from hcsf.rig.base import InputSource, Rig, RigError, RigState
from hcsf.safety.filters import Decision, SafetyFilter
from hcsf.safety.monitor import SafetyMonitor
from hcsf.sim.controls import increment_from_absolute
from hcsf.store import audit
from hcsf.store.db import explain, spare_room, transaction
from hcsf.store.run_lock import RunLock, driven_seconds
from hcsf.store.session_models import SessionRun
from hcsf.store.sessions import finish_session
from hcsf.store.studies import ensure_study
from hcsf.study.clock import Clock
from hcsf.study.conditions import filter_for
from hcsf.study.control import SessionControl
from hcsf.study.recorder import Tick, step_row
from hcsf.study.runtime import configure_process, heap_frozen, realtime_scheduling
from hcsf.study.schedule import start_session
from hcsf.study.starts import StartCheck, check_start
from hcsf.study.telemetry import Frame
from hcsf.study.writer import SessionWriter, WriterError

DEFAULT_COUNTDOWN_S = 5.0
"""Seconds counted down on the wall clock before tick 0 (the participant's hands on the wheel)."""

CLOSE_RETRY_S = 10.0
"""How long a run whose closing write failed is retried (a database that comes back, room
freed) before the runner gives up and leaves it to the sweep (``interrupted``)."""
CTRL_C = "stopped by the operator (Ctrl-C)"
"""The message of a run ended by Ctrl-C (SIGINT) without a handler of the caller's own."""

_NAN3 = np.full(3, np.nan)


class RunnerError(HcsfError):
    """A session cannot be run as asked (bad arguments, a rig at another rate)."""


class RunCloseError(RunnerError):
    """A run could not be closed (its database failed even for the closing write)."""


@dataclass(frozen=True)
class Progress:
    """Where a running session stands, for a progress line or a dashboard (once a second)."""

    t: float
    duration_s: float
    laps: int
    failures: int
    interventions: int
    late_ticks: int
    status: str
    message: str = ""

    @property
    def time_left(self) -> float:
        return max(0.0, self.duration_s - self.t)


@dataclass(frozen=True)
class RunResult:
    """What one session run recorded.

    ``steps`` ticks were recorded (``duration_s`` = steps / rate); ``failures`` counts
    collisions and leaving the track, ``resets`` every reset (failures and standing still),
    ``faults`` the decisions that took the safe path, ``late_ticks`` the ticks the wall clock
    started more than a period late (never skipped).
    """

    run_id: int
    status: str
    duration_s: float
    steps: int
    laps: int
    failures: int
    interventions: int
    condition: str = ""
    resets: int = 0
    faults: int = 0
    late_ticks: int = 0
    pauses: int = 0
    countdown_s: float = 0.0
    message: str = ""


def rig_label(rig: Rig) -> str:
    """The rig's name as stored with the run: ``embedded``, ``assetto-corsa`` or its class name."""
    names = {"EmbeddedRig": "embedded", "AssettoCorsaRig": "assetto-corsa"}
    return getattr(rig, "label", None) or names.get(type(rig).__name__, type(rig).__name__)


def session_ticks(protocol: Protocol, number: int, minutes_scale: float = 1.0) -> int:
    """How many control ticks session ``number`` lasts (its duration × ``minutes_scale`` × rate)."""
    if not (minutes_scale > 0 and math.isfinite(minutes_scale)):
        raise RunnerError(f"minutes_scale must be a positive number, got {minutes_scale!r}")
    seconds = protocol.session(number).duration_s * minutes_scale
    ticks = round(seconds * protocol.study.control_rate_hz)
    if ticks < 1:
        raise RunnerError(f"minutes_scale {minutes_scale:g} leaves session {number} no tick")
    return ticks


def check_rates(rig: Rig, clock: Clock, hz: float) -> None:
    """Refuse (before any countdown) a rig or clock at another rate than the protocol's.

    The line names both rates and where each is set: the rig's ``rate_origin`` where it has
    one (Assetto Corsa: the plugin's config), the protocol's ``study.control_rate_hz``.
    """
    for what, rate in (("rig", rig.control_hz), ("clock", clock.hz)):
        if not math.isclose(rate, hz):
            origin = getattr(rig, "rate_origin", "") if what == "rig" else ""
            raise RunnerError(
                f"the {what} runs at {rate:g} Hz"
                + (f" ({origin})" if origin else "")
                + f", the protocol at {hz:g} Hz (study.control_rate_hz, protocol.toml): "
                "set one to the other (docs/rig.md, Rates)"
            )


def run_session(
    engine: Engine,
    protocol: Protocol,
    code: str,
    number: int,
    *,
    rig: Rig,
    source: InputSource,
    clock: Clock,
    monitor: SafetyMonitor | None,
    actor: str,
    minutes_scale: float = 1.0,
    control: SessionControl | None = None,
    publish: Callable[[Frame], None] | None = None,
    progress: Callable[[Progress], None] | None = None,
    countdown_s: float = DEFAULT_COUNTDOWN_S,
    checked: StartCheck | None = None,
) -> RunResult:
    """Drive session ``number`` of participant ``code`` and record every tick; see the module.

    ``checked`` is the caller's ``check_start`` of this start (hcsf.services.sessions); without
    one it is made here: runs left ``running`` by a dead runner are first marked ``interrupted``
    (so that they count as driven). Refusals (``SessionError``, ``ParticipantError``, ``ProtocolError``: all
    ``HcsfError``) then come before the rig is touched and write nothing. ``minutes_scale`` shortens (or lengthens) the
    protocol's duration, for simulated sessions. ``countdown_s`` is counted on a wall clock
    only and stored in the audit row ``session_clock_start``.
    """
    hz = float(protocol.study.control_rate_hz)
    ticks = session_ticks(protocol, number, minutes_scale)
    check_rates(rig, clock, hz)
    configure_process()
    study_id = protocol.study.id
    if checked is None or (checked.code, checked.number) != (code, number):
        checked = check_start(engine, protocol, code, number, actor)
    condition = checked.condition
    safety_filter = filter_for(protocol.condition(condition), monitor)
    if control is not None and control.aborted.is_set():  # a stop before the run was opened
        raise RunnerError(
            f"session {number} of {code} was not started: {control.message or 'aborted'}; "
            "nothing was recorded"
        )
    run_id, participant_id, lock = _open_run(engine, protocol, code, number, rig_label(rig), actor)
    loop = _Loop(
        rig, source, clock, safety_filter, control or SessionControl(), publish, progress,
        ticks, hz,
    )  # fmt: skip
    status, message, counted = "interrupted", "", 0.0
    try:
        with SessionWriter(engine, run_id, lock=lock) as writer:
            loop.writer = writer
            try:
                # a wall clock's one full collection comes before the countdown, not at tick 0
                with (
                    nullcontext() if clock.virtual else heap_frozen(collect_first=True),
                    nullcontext(False) if clock.virtual else realtime_scheduling() as realtime,
                ):
                    counted = clock.countdown(countdown_s, loop.counting_down,
                                              loop.control.aborted)  # fmt: skip
                    with transaction(engine) as s:
                        audit.record(s, "session_clock_start", actor, study_id=study_id,
                                     participant_id=participant_id, session_run_id=run_id,
                                     clock="virtual" if clock.virtual else "wall",
                                     realtime=realtime, countdown_s=round(counted, 3),
                                     ticks=ticks, minutes_scale=minutes_scale)  # fmt: skip
                    status, message = loop.run()
            except KeyboardInterrupt:
                status, message = "aborted", CTRL_C
    except WriterError as exc:
        status, message = "aborted", str(exc)
    finally:
        steps = _close_run(engine, run_id, status, message, loop, actor, lock)
    return RunResult(
        run_id=run_id, status=status, duration_s=steps / hz, steps=steps, laps=loop.laps,
        failures=loop.failures, interventions=loop.interventions, condition=condition,
        resets=loop.resets, faults=loop.faults, late_ticks=clock.late_ticks,
        pauses=loop.control.pauses, countdown_s=round(counted, 3), message=message,
    )  # fmt: skip


def decide_safely(safety_filter: SafetyFilter, obs: np.ndarray, u_human: np.ndarray) -> Decision:
    """``decide_or_fallback``, also when the filter itself fails: a filter that raises, or
    returns an input that is not finite or outside [-1, 1], gives its safe-path decision with
    ``fault`` saying what went wrong (recorded in the step's ``fault`` column)."""
    try:
        decision = safety_filter.decide_or_fallback(obs, u_human)
    except Exception as exc:  # a filter bug: the safe path, recorded as such
        reason = f"filter raised {type(exc).__name__}: {exc}"
        return safety_filter.fallback_decision(obs, u_human, reason)
    u = np.asarray(decision.u, dtype=float)
    if u.shape != (3,) or not (np.abs(u) <= 1.0).all():  # NaN and infinities fail it too
        reason = f"filter returned {u.tolist()}, not a finite input in [-1, 1]"
        return safety_filter.fallback_decision(obs, u_human, reason)
    return decision


def _open_run(
    engine: Engine, protocol: Protocol, code: str, number: int, rig: str, actor: str
) -> tuple[int, int, RunLock]:
    """Open the run and take its lock in the same transaction (no one sees it unowned)."""
    with transaction(engine) as s:
        study = ensure_study(s, protocol, actor)
        run = start_session(s, protocol, study, code, number, rig, actor)
        lock = RunLock(engine, run.id)
        if not lock.acquire():
            raise RunnerError(f"the lock of session run {run.id} is held by another process")
        try:
            lock.reserve()  # a disk without room for the run's own close refuses it here
            s.flush()
        except BaseException:
            lock.release(remove=True)
            raise
        return run.id, run.participant_id, lock


def _close_run(
    engine: Engine,
    run_id: int,
    status: str,
    message: str,
    loop: _Loop,
    actor: str,
    lock: RunLock,
) -> int:
    """Close the run with its driven time (its recorded steps / rate); returns the steps.

    A closing write that fails is retried for ``CLOSE_RETRY_S`` with the run's closing
    reserve freed and SQLite's page limit raised (``spare_room``). If it still fails, the
    ``RunCloseError`` says how many steps are kept; releasing the lock then lets the sweep
    mark the run interrupted."""
    try:
        try:
            return _finish(engine, run_id, status, message, loop.hz, actor, room=False)
        except RunCloseError:
            raise
        except Exception as first:  # a full disk, a lost database, a refused write
            lock.free_reserve()
            return _retry_close(engine, run_id, status, message, loop, actor, first)
    finally:
        lock.release(remove=True)


def _retry_close(
    engine: Engine,
    run_id: int,
    status: str,
    message: str,
    loop: _Loop,
    actor: str,
    first: Exception,
) -> int:
    """Try the closing write again, with room, every 0.5 s for ``CLOSE_RETRY_S``; then a
    ``RunCloseError`` naming the cause and the steps kept."""
    deadline = time.monotonic() + CLOSE_RETRY_S
    while True:
        try:
            return _finish(engine, run_id, status, message, loop.hz, actor, room=True)
        except RunCloseError:
            raise
        except Exception as again:
            if time.monotonic() >= deadline:
                cause = str(again) if isinstance(again, HcsfError) else explain(again, engine)
                steps = loop.writer.rows_written if loop.writer is not None else 0
                raise RunCloseError(
                    f"session run {run_id} could not be closed as {status}"
                    + (f" ({message})" if message else "")
                    + f": {cause}; the {steps} steps recorded before are kept, and the run "
                    "stays running until `hcsf serve` or the next session start marks it "
                    "interrupted"
                ) from first
        time.sleep(0.5)


def _finish(
    engine: Engine, run_id: int, status: str, message: str, hz: float, actor: str, *, room: bool
) -> int:
    """One closing write: the run's status, its driven time from its stored steps, the reason.

    Returns the steps stored. A retry finds the run already closed where the last try's
    commit went through but SQLite's checkpoint after it failed (reported as an error)."""
    with spare_room(engine) if room else transaction(engine) as s:
        seconds = driven_seconds(s, run_id, hz)
        run = s.get(SessionRun, run_id)
        if run is not None and run.status not in ("running", status):
            raise RunCloseError(
                f"session run {run_id} was closed meanwhile as {run.status} (its runner's lock "
                f"was lost); its {round(seconds * hz)} recorded steps are kept"
            )
        if run is None or run.status == "running":
            finish_session(s, run_id, status, seconds, actor, reason=message)
        return round(seconds * hz)


class _Loop:
    """The ticks of one run and what they counted (the runner's state while it drives)."""

    def __init__(
        self,
        rig: Rig,
        source: InputSource,
        clock: Clock,
        safety_filter: SafetyFilter,
        control: SessionControl,
        publish: Callable[[Frame], None] | None,
        progress: Callable[[Progress], None] | None,
        ticks: int,
        hz: float,
    ) -> None:
        self.rig, self.source, self.clock, self.filter = rig, source, clock, safety_filter
        self.control, self.publish, self.progress = control, publish, progress
        self.ticks, self.hz = ticks, hz
        self.writer: SessionWriter | None = None
        self.k = self.laps = self.failures = self.resets = self.interventions = self.faults = 0
        self.publish_errors = 0

    # --- the loop -----------------------------------------------------------------------------

    def run(self) -> tuple[str, str]:
        """Drive until the last tick or an abort; returns (status, message)."""
        control, clock = self.control, self.clock
        try:
            state = self._observe_or_pause()
            clock.start()
            # at once: a view must not take the first second's ticks for the countdown
            self.report("running")
            while self.k < self.ticks:
                if control.aborted.is_set():
                    return "aborted", control.message
                if control.paused or state is None:
                    state = self._paused()
                    continue
                clock.wait(self.k)
                state = self._tick(state)
                if self.progress is not None and self.k % round(self.hz) == 0:
                    self.report("running")
            self.report("completed")
            return "completed", ""
        except KeyboardInterrupt:
            return "aborted", CTRL_C

    def counting_down(self, left: float) -> None:
        """The countdown's report, once a second."""
        self.report("countdown", f"{math.ceil(left - 1e-9):.0f}")

    def _tick(self, state: RigState) -> RigState | None:
        """One control tick: decide, apply, observe, record. None when the rig failed (paused)."""
        k, hz = self.k, self.hz
        decision = self._decide(state)
        try:
            self.rig.apply(decision.u)
            after = self.rig.observe()
            tel = self.rig.telemetry()
        except RigError as exc:
            self._rig_failed(exc)
            return None
        opponent = after.opponent_distance if math.isfinite(after.opponent_distance) else None
        tick = Tick(k, k / hz, after.margin, tel.pose.x, tel.pose.y, 0.0, after.speed, opponent,
                    after.lap)  # fmt: skip
        assert self.writer is not None
        self.writer.step(step_row(decision, tick))
        self.k += 1
        self.interventions += bool(decision.intervened)
        self.faults += decision.fault is not None
        t_next = self.k / hz
        if after.lap_completed:
            self.laps += 1
            self.writer.event(t_next, "lap", after.last_lap_time)
        if self.publish is not None:
            self._publish(decision, tick, tel)
        if after.failure or after.stationary:
            if after.failure:
                self.failures += 1
                self.writer.event(t_next, "collision" if after.collision else "out_of_track")
            self.writer.event(t_next, "reset")
            self.resets += 1
            try:
                after = self.rig.reset()
            except RigError as exc:
                self._rig_failed(exc)
                return None
            self.source.reset()
            self.clock.hold(self.k)  # a slow reset (Assetto Corsa reconnects) is no lateness
        return after

    def _decide(self, state: RigState) -> Decision:
        """The filter's decision; a failing source or filter takes the filter's safe path."""
        try:
            u_human = increment_from_absolute(self.source.read(), state.controls, self.hz)
        except Exception as exc:  # a broken device must not keep the car from its safe path
            return self.filter.fallback_decision(state.obs, _NAN3, f"input source failed: {exc}")
        return decide_safely(self.filter, state.obs, u_human)

    # --- pauses -------------------------------------------------------------------------------

    def _rig_failed(self, exc: RigError) -> None:
        self.control.pause(self._pause_message(exc), by="rig")

    def _pause_message(self, exc: RigError) -> str:
        return (
            f"rig not responding: {exc}; session paused at {self.k / self.hz:.1f} s, "
            "the data so far is kept; it resumes when the rig answers again, or abort"
        )

    def _observe_or_pause(self) -> RigState | None:
        try:
            return self.rig.observe()
        except RigError as exc:
            self._rig_failed(exc)
            return None

    def _observe_quietly(self) -> RigState | None:
        """A fresh state, or None while the rig still does not answer (the pause goes on)."""
        try:
            return self.rig.observe()
        except RigError as exc:
            self.control.message = self._pause_message(exc)
            return None

    def _paused(self) -> RigState | None:
        """Wait while paused (reporting once a second); then a fresh state, or None."""
        control = self.control
        if self.writer is not None:
            self.writer.hand_over()  # what was driven before the pause is stored meanwhile
        state = None
        while control.paused and not control.aborted.is_set():
            self.report("paused", control.message)
            if control.paused_by == "rig":  # it resumes by itself once the rig answers again
                state = self._observe_quietly()
                if state is not None and control.paused_by == "rig":
                    control.resume()
                    break
                control.wait_while_paused(0.2)
            else:
                control.wait_while_paused(1.0)
        if control.aborted.is_set():
            return None
        if state is None:
            state = self._observe_or_pause()
        self.clock.hold(self.k)
        return state

    # --- views --------------------------------------------------------------------------------

    def report(self, status: str, message: str = "") -> None:
        if self.progress is None:
            return
        t, left = self.k / self.hz, self.ticks / self.hz
        done = (self.laps, self.failures, self.interventions, self.clock.late_ticks)
        self.progress(Progress(t, left, *done, status, message))

    def _publish(self, decision: Decision, tick: Tick, tel: object) -> None:
        """Hand the tick to the views; a failing reader never stops the loop (counted)."""
        u_h = tuple(float(v) for v in decision.u_human)
        u = tuple(float(v) for v in decision.u)
        delta = tuple(b - a for a, b in zip(u_h, u, strict=True))
        v = decision.v
        frame = Frame(
            step=tick.step, t=tick.t, time_left=(self.ticks - self.k) / self.hz,
            u_human=u_h, u=u, delta=delta, intervened=bool(decision.intervened),
            laps=self.laps, failures=self.failures, interventions=self.interventions,
            status="running", telemetry=asdict(tel),
            value=float(v) if v is not None and math.isfinite(v) else None,
            im=math.sqrt(sum(d * d for d in delta)) if all(map(math.isfinite, delta)) else None,
            wall_time=time.time(),
        )  # fmt: skip
        try:
            self.publish(frame)  # type: ignore[misc]
        except Exception:
            self.publish_errors += 1

"""The session's clocks: a drift-free fixed-rate wall clock for live sessions, a virtual one for simulation.

Tick k of a session is due at ``k / hz`` seconds of session time. ``WallClock`` sleeps until
then on ``time.monotonic``, measuring every tick against the fixed schedule t0 + k/hz (never
against the previous tick), so sleep errors never accumulate. A tick that starts late runs at
once (none is skipped) and is counted. ``PacedClock`` is the wall clock of a rig that paces
the loop itself (Assetto Corsa: ``observe`` waits for the plugin's next state, and the control
must answer that state before the plugin sends the next one), so it never sleeps. ``VirtualClock``
never sleeps: session time is simply k / hz, so a simulated session runs as fast as the CPU
allows and repeats exactly. ``clock_for(rig, hz)`` picks the live one a rig needs.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np


class Clock(Protocol):
    """What the session runner needs of time: start, wait for tick k, hold still while paused."""

    hz: float
    late_ticks: int
    """Ticks that started more than ``late_after`` seconds after their due time."""

    def start(self) -> None:
        """Tick 0 is due now."""
        ...

    def wait(self, k: int) -> float:
        """Block until tick ``k`` is due (a wall clock) and return how late it starts (s, ≥ 0)."""
        ...

    def hold(self, k: int) -> None:
        """Re-anchor the schedule so that an overdue tick ``k`` is due now (after a pause)."""
        ...

    def countdown(
        self, seconds: float, tick: Callable[[float], None], stop: threading.Event
    ) -> float:
        """Count ``seconds`` down before the session starts, calling ``tick(remaining)`` each
        second; returns the seconds actually counted (less when ``stop`` was set)."""
        ...

    @property
    def virtual(self) -> bool:
        """True for a clock that never sleeps."""
        ...


class WallClock:
    """Fixed-rate ticks on the monotonic clock: tick k is due at t0 + k/hz, drift-free.

    ``lateness`` keeps every tick's lateness (s) for the benchmark's percentiles;
    ``late_ticks`` counts those later than ``late_after`` (default: one whole period, i.e. the
    tick started when the next one was already due).
    """

    virtual = False

    def __init__(
        self,
        hz: float = 30.0,
        *,
        late_after: float | None = None,
        now: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not hz > 0:
            raise ValueError(f"hz must be > 0, got {hz}")
        self.hz = float(hz)
        self.period = 1.0 / self.hz
        self.late_after = self.period if late_after is None else float(late_after)
        self._now = now
        self._sleep = sleep
        self._t0: float | None = None
        self._lateness: list[float] = []
        self.late_ticks = 0

    def start(self) -> None:
        self._t0 = self._now()

    def due(self, k: int) -> float:
        """The monotonic time at which tick ``k`` is due."""
        if self._t0 is None:
            raise RuntimeError("the clock has not been started")
        return self._t0 + k * self.period

    def wait(self, k: int) -> float:
        due = self.due(k)
        while (remaining := due - self._now()) > 0:
            self._sleep(remaining)
        late = self._now() - due
        self._lateness.append(late)
        if late > self.late_after:
            self.late_ticks += 1
        return late

    def hold(self, k: int) -> None:
        """After a pause or a slow reset: tick ``k`` is due now if it is overdue (never earlier)."""
        self._t0 = max(self.due(k), self._now()) - k * self.period

    def countdown(
        self, seconds: float, tick: Callable[[float], None], stop: threading.Event
    ) -> float:
        start = self._now()
        end = start + max(0.0, seconds)
        while not stop.is_set() and (remaining := end - self._now()) > 0:
            tick(remaining)
            stop.wait(remaining - math.ceil(remaining) + 1.0)  # to the next whole second
        return self._now() - start

    @property
    def lateness(self) -> np.ndarray:
        """Every waited tick's lateness (s), in order."""
        return np.asarray(self._lateness)


class PacedClock(WallClock):
    """Ticks paced by the rig: each starts as soon as it is asked for, right after the rig's
    ``observe`` returned its next state, so the tick's control answers the state it was
    decided on (a wall clock's sleep would send it after the rig's next state: one period late).

    Lateness is measured as on ``WallClock``, against t0 + k/hz, with the schedule moved to any
    tick that starts early (the rig's clock runs a little fast): a rig slower than its rate, or
    a loop that cannot keep up, shows as late ticks, a rig that drifts ahead never does.
    """

    def wait(self, k: int) -> float:
        now = self._now()
        if now < self.due(k):
            self._t0 = now - k * self.period
        late = now - self.due(k)
        self._lateness.append(late)
        if late > self.late_after:
            self.late_ticks += 1
        return late


def clock_for(rig: object, hz: float) -> WallClock:
    """The live clock of a session on ``rig``: ``PacedClock`` for a rig whose ``paces_ticks``
    says its ``observe`` waits for its next state (Assetto Corsa), else ``WallClock``."""
    return PacedClock(hz) if getattr(rig, "paces_ticks", False) else WallClock(hz)


class VirtualClock:
    """Session time without sleeping: every tick is due the moment it is asked for."""

    virtual = True

    def __init__(self, hz: float = 30.0) -> None:
        if not hz > 0:
            raise ValueError(f"hz must be > 0, got {hz}")
        self.hz = float(hz)
        self.late_ticks = 0
        self.ticks = 0

    def start(self) -> None:
        self.ticks = 0

    def wait(self, k: int) -> float:
        self.ticks = k + 1
        return 0.0

    def hold(self, k: int) -> None:
        """Nothing to re-anchor: session time is k / hz."""

    def countdown(
        self, seconds: float, tick: Callable[[float], None], stop: threading.Event
    ) -> float:
        """No countdown in simulation: nobody is waiting to drive."""
        return 0.0

    @property
    def lateness(self) -> np.ndarray:
        return np.zeros(self.ticks)

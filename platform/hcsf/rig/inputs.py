"""Input sources: absolute wheel and pedal positions from a synthetic driver or a person.

Both give absolute [steer, throttle, brake] in [-1, 1] (steer +1 = full lock left,
pedals -1 = released); ``human_action`` turns them into the rig's action increment by
the simulator's one conversion, ``hcsf.sim.controls.increment_from_absolute``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hcsf.rig.base import InputSource, RigState
from hcsf.sim.controls import NEUTRAL, increment_from_absolute
from hcsf.sim.drivers import Driver, SyntheticDriver
from hcsf.sim.follower import CarView
from hcsf.sim.raceline import RacingLine


def human_action(
    source: InputSource, state: RigState, control_hz: float = 30.0
) -> NDArray[np.float64]:
    """The increment that moves the car's controls toward the source's absolute positions."""
    return increment_from_absolute(source.read(), state.controls, control_hz)


class DriverSees(Protocol):
    """A rig a synthetic driver can drive: its reference path and what the driver sees."""

    @property
    def line(self) -> RacingLine: ...

    def car_view(self) -> CarView: ...


class SyntheticInput:
    """A synthetic driver's wheel and pedals (``hcsf.sim.drivers``) reading a rig's car.

    ``SyntheticInput.of_skill(rig, skill, session=, seed=)`` makes the paper's synthetic
    person of a skill level (1-5); any one-car ``Driver`` works with ``SyntheticInput(
    driver, rig.car_view)``. It never sleeps: one ``read`` is one tick of the driver.
    """

    def __init__(self, driver: Driver, view: Callable[[], CarView]) -> None:
        self.driver = driver
        self.view = view

    @classmethod
    def of_skill(
        cls, rig: DriverSees, skill: int, *, session: int = 0, seed: int | None = None
    ) -> SyntheticInput:
        """A ``SyntheticDriver`` of ``skill`` in its ``session``-th session (0-based)."""
        return cls(SyntheticDriver(rig.line, skill, session=session, seed=seed), rig.car_view)

    def read(self) -> NDArray[np.float64]:
        """The driver's absolute inputs for what it sees now."""
        return self.driver.act(self.view())[0].copy()

    def reset(self) -> None:
        """Forget the driver's memory (delays, noise) after a rig reset."""
        self.driver.reset()


@dataclass(frozen=True)
class StalePolicy:
    """What ``LiveInput.read`` gives while the input is stale (no push for too long).

    By default the wheel is held where it was, the throttle released, the brake held:
    the car neither speeds up nor loses the braking the person was applying, and the
    safety filter (when there is one) still sees a well-defined human input.
    """

    hold_steer: bool = True
    release_throttle: bool = True
    hold_brake: bool = True

    def apply(self, last: NDArray[np.float64]) -> NDArray[np.float64]:
        """The stale reading from the last pushed positions."""
        out = last.copy()
        if not self.hold_steer:
            out[0] = NEUTRAL[0]
        if self.release_throttle:
            out[1] = NEUTRAL[1]
        if not self.hold_brake:
            out[2] = NEUTRAL[2]
        return out


class LiveInput:
    """Absolute positions pushed by a person's device from outside the loop (thread-safe).

    ``push`` (any thread: a gamepad reader, the browser drive view's websocket) stores the
    latest positions; ``read`` (the loop) returns them. If no push came for more than
    ``stale_after`` seconds of ``clock`` the input is stale: ``read`` returns the
    ``StalePolicy`` reading and counts it (``stale_reads``; ``stale_spells`` counts the
    changes from fresh to stale). Before the first push the reading is neutral and stale.
    A push with NaN or the wrong shape is refused (``ValueError``, counted in ``rejected``);
    values outside [-1, 1] are clipped.

    Examples
    --------
    >>> now = [0.0]
    >>> live = LiveInput(stale_after=0.2, clock=lambda: now[0])
    >>> live.push([0.1, 0.5, -1.0])
    >>> live.read()
    array([ 0.1,  0.5, -1. ])
    >>> now[0] = 0.5
    >>> live.read(), live.stale_reads
    (array([ 0.1, -1. , -1. ]), 1)
    """

    def __init__(
        self,
        *,
        stale_after: float = 0.25,
        clock: Callable[[], float] = time.monotonic,
        policy: StalePolicy | None = None,
    ) -> None:
        if not stale_after > 0:
            raise ValueError(f"stale_after must be > 0 s, got {stale_after}")
        self.stale_after = stale_after
        self.clock = clock
        self.policy = policy or StalePolicy()
        self._lock = threading.Lock()
        self._last = NEUTRAL.copy()
        self._pushed_at: float | None = None
        self._was_stale = False
        self.pushes = 0
        self.rejected = 0
        self.stale_reads = 0
        self.stale_spells = 0

    def push(self, positions: ArrayLike) -> None:
        """Store the device's absolute [steer, throttle, brake] (clipped to [-1, 1])."""
        u = np.asarray(positions, dtype=float)
        if u.shape != (3,) or not np.isfinite(u).all():
            with self._lock:
                self.rejected += 1
            raise ValueError(f"input must be 3 finite numbers, got {np.asarray(positions)!r}")
        u = np.clip(u, -1.0, 1.0)
        now = self.clock()
        with self._lock:
            self._last = u
            self._pushed_at = now
            self._was_stale = False  # a push ends a stale spell
            self.pushes += 1

    def read(self) -> NDArray[np.float64]:
        """The latest positions, or the stale reading if none came for ``stale_after`` s."""
        now = self.clock()
        with self._lock:
            stale = self._pushed_at is None or now - self._pushed_at > self.stale_after
            if not stale:
                self._was_stale = False
                return self._last.copy()
            self.stale_reads += 1
            if not self._was_stale:
                self.stale_spells += 1
                self._was_stale = True
            return self.policy.apply(self._last)

    @property
    def stale(self) -> bool:
        """Whether a read now would be stale."""
        with self._lock:
            return self._pushed_at is None or self.clock() - self._pushed_at > self.stale_after

    def reset(self) -> None:
        """Nothing to forget: the person's hands stay on the wheel across a rig reset."""

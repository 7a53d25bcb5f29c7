"""The rig interface: what the session runner sees of a car, and what it reads of a person.

A ``Rig`` is one ego car in some simulator (the embedded one, or Assetto Corsa behind
its plugin): ``observe`` gives the paper's 133-value observation with the values the
runner needs (margin, speed, laps, failure flags, a sequence number), ``apply`` takes
one action increment, ``reset`` puts the car at rest on the closest point of the
reference path, ``telemetry`` is a small record for a view. An ``InputSource`` gives
absolute wheel and pedal positions; ``hcsf.rig.inputs.human_action`` turns them into
the increment by the simulator's one conversion.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray


class RigError(RuntimeError):
    """A rig cannot go on: the runner pauses the session and keeps what it has."""


class RigNotResponding(RigError):
    """The rig sent nothing fresh for longer than its timeout (or said it disconnects)."""


class RigProtocolError(RigError):
    """The rig answered, but not as its protocol says (at connect time or in a reply)."""


@dataclass(frozen=True)
class RigState:
    """One fresh state of the ego car, as ``Rig.observe`` returns it.

    ``seq`` grows by at least one with every new state the rig delivers (never reset, not
    even by ``reset``), so a runner can tell a fresh state from a repeated one. ``time`` is
    the rig's own clock (s). ``controls`` are the absolute [steer, throttle, brake] the car
    is driving with, the ``controls`` of ``increment_from_absolute``.
    """

    obs: NDArray[np.float32]
    seq: int
    time: float
    margin: float
    edge_distance: float
    opponent_distance: float
    speed: float
    lap: int
    lap_time: float
    last_lap_time: float | None
    lap_completed: bool
    progress: float
    failure: bool
    collision: bool
    out_of_track: bool
    stationary: bool
    controls: NDArray[np.float64]


@dataclass(frozen=True)
class Pose:
    """Position (m) and heading (rad, world frame) of a car on the flat track plane."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Telemetry:
    """What a drive view or dashboard shows of the latest state (plain, JSON-ready values)."""

    seq: int
    time: float
    pose: Pose
    speed: float
    controls: tuple[float, float, float]
    margin: float
    lap: int
    lap_time: float
    progress: float
    opponent: Pose | None
    opponent_speed: float | None


@runtime_checkable
class Rig(Protocol):
    """One ego car: observe, apply, reset, telemetry, close."""

    control_hz: float

    def observe(self) -> RigState:
        """The state after the last ``apply`` (a fresh one, never a stale repeat)."""
        ...

    def apply(self, action: ArrayLike) -> None:
        """Apply one action increment in [-1, 1]^3 (rate-limited per channel, NaN refused)."""
        ...

    def reset(self) -> RigState:
        """Put the car at rest on the closest point of the reference path; its first state."""
        ...

    def telemetry(self) -> Telemetry:
        """The latest state as a record for a view."""
        ...

    def close(self) -> None:
        """Release the simulator or the connection (idempotent)."""
        ...


@runtime_checkable
class InputSource(Protocol):
    """Wheel and pedals: ``read`` gives absolute [steer, throttle, brake] in [-1, 1]."""

    def read(self) -> NDArray[np.float64]:
        """Absolute positions now (shape (3,)); a source never blocks."""
        ...

    def reset(self) -> None:
        """Called after the rig reset the car (a synthetic driver forgets its memory)."""
        ...

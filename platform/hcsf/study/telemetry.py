"""Telemetry of a running session: the loop publishes a frame per tick, views read the latest.

``Publisher`` keeps the newest frame and a short history behind a lock; ``publish`` never
blocks on a reader (it replaces, it does not queue), so a slow dashboard or drive view can
never hold up the 30 Hz loop. Readers poll ``latest`` or ``since(seq)`` from their own thread.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Frame:
    """One tick as a view sees it: where the car is, what the driver and the filter did.

    ``telemetry`` is ``dataclasses.asdict`` of the rig's ``Telemetry``; ``u_human`` and ``u``
    the driver's and the applied increments, ``delta`` = u − u_human (the paper's visual cues:
    steering and pedal corrections), ``im`` its ℓ2 norm (the paper's input modification I.M.;
    None when the driver's input was not finite), ``value`` the monitor's V(x) of the tick
    (None where no monitor evaluated it); counts are the session's so far. ``wall_time`` is
    ``time.time()`` when the loop published the frame, so that a view can measure its lag.
    """

    step: int
    t: float
    time_left: float
    u_human: tuple[float, float, float]
    u: tuple[float, float, float]
    delta: tuple[float, float, float]
    intervened: bool
    laps: int
    failures: int
    interventions: int
    status: str
    telemetry: dict[str, Any] = field(default_factory=dict)
    value: float | None = None
    im: float | None = None
    wall_time: float = 0.0


class Publisher:
    """The newest frames of one session for in-process readers (thread-safe, never blocking)."""

    def __init__(self, history: int = 90) -> None:
        self._lock = threading.Lock()
        self._frames: deque[Frame] = deque(maxlen=history)
        self.published = 0

    def __call__(self, frame: Frame) -> None:
        with self._lock:
            self._frames.append(frame)
            self.published += 1

    def latest(self) -> Frame | None:
        """The newest frame, or None before the first tick."""
        with self._lock:
            return self._frames[-1] if self._frames else None

    def since(self, step: int) -> list[Frame]:
        """Frames newer than ``step`` still held (at most ``history``), oldest first."""
        with self._lock:
            return [f for f in self._frames if f.step > step]

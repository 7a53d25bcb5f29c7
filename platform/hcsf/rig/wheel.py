"""The participant's wheel and pedals on this PC, read through SDL2 (``pip install 'hcsf-study[wheel]'``).

``WheelInput`` is an input source like ``LiveInput``: ``read`` gives absolute [steer,
throttle, brake] in [-1, 1] (steer +1 = full lock left, pedals -1 = released). It reads the
device on the loop's own tick (``SDL_JoystickUpdate`` then the axes), so the reading is as
fresh as the tick, and it reads it while another window (the game's) has focus
(``SDL_HINT_JOYSTICK_ALLOW_BACKGROUND_EVENTS``). The raw axes are mapped by the rig's one
calibration, the drive view's (``<data_dir>/rig/input-calibration.json``, made on
``/drive/calibrate``), by the same rules as ``static/drive/input.js``: SDL's int16 axis is
first scaled to the Gamepad API's [-1, 1].

Without hardware, SDL's own virtual wheel (``SDL_JoystickAttachVirtual``) is read the same way:
the tests and ``tests/bench/bench_wheel.py`` drive one.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from hcsf.rig.base import RigError
from hcsf.rig.inputs import StalePolicy
from hcsf.sim.controls import NEUTRAL


class WheelError(RigError):
    """The wheel cannot be used: SDL2 missing, no such device, or axes it does not have."""


class SteerCalibration(Protocol):
    """The wheel's axis and its raw readings at the locks and centre (``SteerAxis``)."""

    @property
    def axis(self) -> int: ...
    @property
    def left(self) -> float: ...
    @property
    def centre(self) -> float: ...
    @property
    def right(self) -> float: ...
    @property
    def dead_zone(self) -> float: ...


class PedalCalibration(Protocol):
    """A pedal's axis and its raw readings released and pressed (``PedalAxis``)."""

    @property
    def axis(self) -> int: ...
    @property
    def released(self) -> float: ...
    @property
    def pressed(self) -> float: ...
    @property
    def dead_zone(self) -> float: ...


class WheelCalibration(Protocol):
    """The drive view's calibration (``hcsf.web.calibration.Calibration``), as read here."""

    @property
    def steer(self) -> SteerCalibration: ...
    @property
    def throttle(self) -> PedalCalibration: ...
    @property
    def brake(self) -> PedalCalibration: ...


def scaled(value: int) -> float:
    """SDL's int16 axis reading as the Gamepad API's [-1, 1] (-32768 → -1, 32767 → +1)."""
    return (value + 32768) / 32767.5 - 1.0


def steer_of(raw: float, axis: SteerCalibration) -> float:
    """A wheel reading as [-1, 1], +1 at the left lock, the dead zone taken out (input.js)."""
    d = raw - axis.centre
    to_left = axis.left - axis.centre
    toward_left = to_left != 0 and np.sign(d) == np.sign(to_left)
    s = d / to_left if toward_left else -d / (axis.right - axis.centre)
    s = min(1.0, max(-1.0, s))
    dz = axis.dead_zone
    if abs(s) <= dz:
        return 0.0
    return float(np.sign(s) * (abs(s) - dz) / (1 - dz))


def pedal_of(raw: float, axis: PedalCalibration) -> float:
    """A pedal reading as [-1, 1], -1 released; an inverted axis works alike (input.js)."""
    p = min(1.0, max(0.0, (raw - axis.released) / (axis.pressed - axis.released)))
    dz = axis.dead_zone
    p = 0.0 if p <= dz else (p - dz) / (1 - dz)
    return 2 * p - 1


def calibrated(raw: Sequence[float], cal: WheelCalibration) -> NDArray[np.float64]:
    """Raw axes in [-1, 1] (by index) as absolute [steer, throttle, brake]."""
    return np.array(
        [
            steer_of(raw[cal.steer.axis], cal.steer),
            pedal_of(raw[cal.throttle.axis], cal.throttle),
            pedal_of(raw[cal.brake.axis], cal.brake),
        ]
    )


def sdl() -> Any:
    """The ``sdl2`` module, or ``WheelError`` saying how to install it."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "Using SDL2 binaries from pysdl2-dll ..."
            import sdl2
    except ImportError as exc:
        raise WheelError(
            f"the wheel input needs SDL2 ({exc}): pip install 'hcsf-study[wheel]'"
        ) from None
    return sdl2


def open_sdl_joysticks() -> Any:
    """SDL's joystick subsystem, started to read devices while another window has focus."""
    s = sdl()
    s.SDL_SetHint(s.SDL_HINT_JOYSTICK_ALLOW_BACKGROUND_EVENTS, b"1")
    if s.SDL_InitSubSystem(s.SDL_INIT_JOYSTICK) != 0:
        raise WheelError(f"SDL could not start its joysticks: {s.SDL_GetError().decode()}")
    return s


@dataclass(frozen=True)
class Device:
    """A joystick SDL sees: its index, name, and whether SDL knows it as a wheel."""

    index: int
    name: str
    wheel: bool

    def __str__(self) -> str:
        return f"{self.name!r}" + (" (wheel)" if self.wheel else "")


def devices(s: Any) -> list[Device]:
    """The joysticks SDL sees now."""
    s.SDL_JoystickUpdate()
    found = []
    for i in range(s.SDL_NumJoysticks()):
        name = (s.SDL_JoystickNameForIndex(i) or b"").decode("utf-8", "replace")
        wheel = s.SDL_JoystickGetDeviceType(i) == s.SDL_JOYSTICK_TYPE_WHEEL
        found.append(Device(i, name, wheel))
    return found


def choose(found: list[Device], name: str | None) -> Device:
    """The device named ``name`` (exact, else the first whose name contains it, any case), or
    without a name the first wheel; else ``WheelError`` naming every device seen."""
    if name is None:
        pick = next((d for d in found if d.wheel), None)
        wanted = "no wheel"
    else:
        exact = [d for d in found if d.name == name]
        pick = (exact or [d for d in found if name.lower() in d.name.lower()] or [None])[0]
        wanted = f"no input device named {name!r}"
    if pick is None:
        seen = ", ".join(str(d) for d in found) or "none"
        raise WheelError(f"{wanted} is connected (devices seen: {seen})")
    return pick


class WheelInput:
    """The participant's wheel and pedals through SDL2, calibrated; an ``InputSource``.

    ``WheelInput(calibration, name)`` opens the device ``name`` picks (``choose``), or the
    first wheel. ``read`` updates SDL and maps the calibrated axes. A device unplugged during
    the session reads as ``StalePolicy`` does for a silent ``LiveInput`` (wheel held, throttle
    released, brake held), counted in ``detached_reads``; every ``retry_every`` seconds a read
    looks for a device of the same name and goes on with it once it is back (``reopened``).
    ``close`` gives the device back.
    """

    def __init__(
        self, calibration: WheelCalibration, name: str | None = None, *,
        policy: StalePolicy | None = None, retry_every: float = 0.5,
    ) -> None:  # fmt: skip
        self.calibration = calibration
        self.policy = policy or StalePolicy()
        self.retry_every = retry_every
        self._tried_at = float("-inf")
        self.reopened = 0
        self._sdl = open_sdl_joysticks()
        try:
            self.device = choose(devices(self._sdl), name)
            self._js = self._sdl.SDL_JoystickOpen(self.device.index)
            if not self._js:
                raise WheelError(f"SDL could not open {self.device}: {self._error()}")
            self._check_axes()
        except BaseException:
            self.close()
            raise
        self._last = NEUTRAL.copy()
        self.reads = 0
        self.detached_reads = 0

    def _error(self) -> str:
        return self._sdl.SDL_GetError().decode("utf-8", "replace")

    def _wanted_axes(self) -> dict[str, int]:
        """The calibration's axis of each control."""
        cal = self.calibration
        return {"steer": cal.steer.axis, "throttle": cal.throttle.axis, "brake": cal.brake.axis}

    def _check_axes(self) -> None:
        """Refuse a calibration naming an axis the device does not have."""
        n = self._sdl.SDL_JoystickNumAxes(self._js)
        missing = {k: v for k, v in self._wanted_axes().items() if v >= n}
        if missing:
            raise WheelError(
                f"{self.device} has {n} axes; the calibration wants {missing}: "
                "calibrate this device again"
            )

    def raw_axes(self) -> list[float]:
        """Every axis of the device now, scaled to [-1, 1]."""
        s = self._sdl
        s.SDL_JoystickUpdate()
        return [
            scaled(s.SDL_JoystickGetAxis(self._js, i))
            for i in range(s.SDL_JoystickNumAxes(self._js))
        ]

    def read(self) -> NDArray[np.float64]:
        """The calibrated positions now (the stale reading while the device is gone)."""
        self.reads += 1
        if self._sdl is None or not self._attached():
            self.detached_reads += 1
            return self.policy.apply(self._last)
        self._last = calibrated(self.raw_axes(), self.calibration)
        return self._last.copy()

    def _attached(self) -> bool:
        """Whether the device is there, reopening it (by name) when it came back."""
        s = self._sdl
        if self._js and s.SDL_JoystickGetAttached(self._js):
            return True
        now = time.monotonic()
        if now - self._tried_at < self.retry_every:
            return False
        self._tried_at = now
        back = [d for d in devices(s) if d.name == self.device.name]
        js = s.SDL_JoystickOpen(back[0].index) if back else None
        if not js:
            return False
        if max(self._wanted_axes().values()) >= s.SDL_JoystickNumAxes(js):
            s.SDL_JoystickClose(js)  # a device of that name without the calibrated axes
            return False
        if self._js:
            s.SDL_JoystickClose(self._js)
        self._js, self.device = js, back[0]
        self.reopened += 1
        return True

    def reset(self) -> None:
        """Nothing to forget: the person's hands stay on the wheel across a rig reset."""

    def close(self) -> None:
        """Close the device and SDL's joysticks (once; later calls do nothing)."""
        js, self._js = getattr(self, "_js", None), None
        if js:
            self._sdl.SDL_JoystickClose(js)
        if getattr(self, "_sdl", None) is not None:
            self._sdl.SDL_QuitSubSystem(self._sdl.SDL_INIT_JOYSTICK)
            self._sdl = None

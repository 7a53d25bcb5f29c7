"""Stand-in for the Linux event device the plugin's vJoy path writes (``vjoy_linux.py``).

With ``vjoy_executed_by_server`` the plugin's ``car_control.Controls`` opens a ``vJoy``;
under CPython on Linux that is ``vjoy_linux.vJoy``, which opens ``/dev/input/event11`` for
writing and writes each control as input events (``struct 'llHHi'``: time, type, code,
value): ``EV_ABS`` code 0 (steer), 1 (throttle), 3 (brake), each in [-32767, 32767], then a
``SYN`` event. ``install(on_report)`` makes ``open`` of that one path return an
``EventDevice`` (every other path opens as usual), so ``vjoy_linux`` runs unmodified; each
``SYN`` is one control applied: ``on_report(steer, throttle, brake)``, the raw axis values.
"""

from __future__ import annotations

import builtins
import struct
from collections.abc import Callable

NODE = "/dev/input/event11"
EVENT = struct.Struct("llHHi")  # struct input_event as vjoy_linux packs it (native sizes)
EV_SYN, EV_ABS = 0x00, 0x03
AXES = {0x00: "steer", 0x01: "throttle", 0x03: "brake"}  # the codes vjoy_linux writes

Report = Callable[[int, int, int], None]


class EventDevice:
    """A writable event node: decodes whole events; each SYN reports the axes' values."""

    def __init__(self, on_report: Report) -> None:
        self.on_report = on_report
        self.axes = {"steer": 0, "throttle": -32767, "brake": -32767}
        self._pending = b""
        self.closed = False

    def write(self, data: bytes) -> int:
        """Take bytes of events (any split); report at each SYN."""
        self._pending += bytes(data)
        while len(self._pending) >= EVENT.size:
            event, self._pending = self._pending[: EVENT.size], self._pending[EVENT.size :]
            _, _, kind, code, value = EVENT.unpack(event)
            if kind == EV_ABS and code in AXES:
                self.axes[AXES[code]] = value
            elif kind == EV_SYN:
                a = self.axes
                self.on_report(a["steer"], a["throttle"], a["brake"])
        return len(data)

    def flush(self) -> None:
        """Events are handled as written."""

    def close(self) -> None:
        self.closed = True


def install(on_report: Report) -> EventDevice:
    """Route ``open(NODE, 'wb')`` to one ``EventDevice``; every other path opens as usual."""
    device = EventDevice(on_report)
    real_open = builtins.open

    def open_(file: object, mode: str = "r", *args: object, **kwargs: object) -> object:
        if file == NODE and "w" in mode:
            device.closed = False
            return device
        return real_open(file, mode, *args, **kwargs)  # type: ignore[call-overload]

    builtins.open = open_  # type: ignore[assignment]
    return device

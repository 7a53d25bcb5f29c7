"""SDL's own virtual wheel: a device ``WheelInput`` reads like a real one, without hardware."""

from __future__ import annotations

import os
from typing import Any

from hcsf.rig.wheel import open_sdl_joysticks

AXES, BUTTONS = 3, 4
"""A wheel with three axes (wheel, throttle, brake) and four buttons, like a pedal set's."""


class VirtualWheel:
    """An attached SDL virtual wheel whose axes the test sets (raw int16 values)."""

    def __init__(self) -> None:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        self.sdl: Any = open_sdl_joysticks()
        self.plug_in()

    def plug_in(self) -> None:
        """Attach the device (again, after ``unplug``: SDL gives it a new instance)."""
        self.index = self.sdl.SDL_JoystickAttachVirtual(
            self.sdl.SDL_JOYSTICK_TYPE_WHEEL, AXES, BUTTONS, 0
        )
        assert self.index >= 0, self.sdl.SDL_GetError()
        self.js = self.sdl.SDL_JoystickOpen(self.index)
        assert self.js, self.sdl.SDL_GetError()

    def set(self, steer: int, throttle: int, brake: int) -> None:
        """Set the three raw axes (as a person turns the wheel and presses the pedals)."""
        for axis, value in enumerate((steer, throttle, brake)):
            assert self.sdl.SDL_JoystickSetVirtualAxis(self.js, axis, value) == 0

    def unplug(self) -> None:
        """Detach the device, as a cable pulled out."""
        if self.js:
            self.sdl.SDL_JoystickClose(self.js)
            self.js = None
            self.sdl.SDL_JoystickDetachVirtual(self.index)

    def close(self) -> None:
        self.unplug()
        self.sdl.SDL_QuitSubSystem(self.sdl.SDL_INIT_JOYSTICK)


CALIBRATION = {
    "device": "Virtual Wheel",
    "steer": {"axis": 0, "left": -1.0, "centre": 0.0, "right": 1.0, "dead_zone": 0.02},
    "throttle": {"axis": 1, "released": 1.0, "pressed": -1.0, "dead_zone": 0.05},
    "brake": {"axis": 2, "released": 1.0, "pressed": -1.0, "dead_zone": 0.05},
}
"""A calibration as /drive/calibrate posts it: the wheel left at -1, pedals inverted (+1 released)."""

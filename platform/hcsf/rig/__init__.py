"""Rigs (where the car is) and input sources (where the person's inputs come from).

- ``Rig``: ``observe`` -> ``RigState`` (the 133-value observation, margin, speed, laps,
  failure flags, a sequence number), ``apply(action)``, ``reset``, ``telemetry``, ``close``.
- ``EmbeddedRig``: the embedded simulator, one car and its default opponent.
- ``AssettoCorsaRig``: Assetto Corsa through its plugin's sockets (``AcConfig``).
- ``InputSource``: ``read`` -> absolute [steer, throttle, brake]; ``SyntheticInput``
  (a synthetic driver of a given skill), ``LiveInput`` (pushed by a person's device) and
  ``WheelInput`` (the wheel and pedals of this PC through SDL2, ``hcsf.rig.wheel``).
- ``human_action(source, state)``: the increment the rig takes, by the simulator's one
  conversion ``hcsf.sim.controls.increment_from_absolute``.

See docs/rig.md.
"""

from hcsf.rig.assetto import AcConfig, AcCounters, AssettoCorsaRig
from hcsf.rig.base import (
    InputSource,
    Pose,
    Rig,
    RigError,
    RigNotResponding,
    RigProtocolError,
    RigState,
    Telemetry,
)
from hcsf.rig.embedded import EmbeddedRig
from hcsf.rig.inputs import LiveInput, StalePolicy, SyntheticInput, human_action
from hcsf.rig.wheel import WheelError, WheelInput

__all__ = [
    "AcConfig",
    "AcCounters",
    "AssettoCorsaRig",
    "EmbeddedRig",
    "InputSource",
    "LiveInput",
    "Pose",
    "Rig",
    "RigError",
    "RigNotResponding",
    "RigProtocolError",
    "RigState",
    "StalePolicy",
    "SyntheticInput",
    "Telemetry",
    "WheelError",
    "WheelInput",
    "human_action",
]

"""Controls: the action increment the environment takes, and absolute wheel/pedal inputs.

The car's controls are ``c = [steer, throttle, brake]``, each in [-1, 1]:
steer -1 = full lock right, +1 = full lock left; pedals -1 = released, +1 = fully
pressed (the assetto_corsa_gym convention). An action ``a`` in [-1, 1]^3 is an
increment scaled by a per-channel rate limit (steering 900 deg/s of wheel over a
320 deg half lock, pedals 12 /s), divided by the control rate:

    c_next = clip(c + a * RATE / control_hz, -1, 1)

A driver gives absolute positions ``u``; the one conversion to an action is

    a = clip((u - c) * control_hz / RATE, -1, 1)

so that applying ``a`` moves the controls as far toward ``u`` as the rate limit allows.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: Steering wheel rotation at full lock (degrees) and its rate limit (deg/s).
STEER_LOCK_DEG = 320.0
STEER_RATE_DEG = 900.0
#: Pedal rate limit in normalised units per second (the [-1, 1] range is 2 units).
PEDAL_RATE = 12.0
#: Rate limits of [steer, throttle, brake] in normalised units per second.
RATE = np.array([STEER_RATE_DEG / STEER_LOCK_DEG, PEDAL_RATE, PEDAL_RATE])
#: Controls of a car at rest: wheel straight, pedals released.
NEUTRAL = np.array([0.0, -1.0, -1.0])
CONTROL_HZ = 30.0


def check_action(action: ArrayLike, n: int) -> Array:
    """Validate an action batch: shape (n, 3), NaN refused, values clipped to [-1, 1].

    Raises
    ------
    ValueError
        If the shape is wrong or any value is NaN (nothing is applied then).
    """
    a = np.asarray(action, dtype=float)
    if a.shape == (3,) and n == 1:
        a = a[None, :]
    if a.shape != (n, 3):
        raise ValueError(f"action must have shape ({n}, 3), got {a.shape}")
    if np.isnan(a).any():
        rows = sorted({int(i) for i in np.argwhere(np.isnan(a))[:, 0]})
        raise ValueError(f"action contains NaN (rows {rows}); refused")
    return np.minimum(np.maximum(a, -1.0), 1.0)


def apply_increment(controls: Array, action: Array, control_hz: float = CONTROL_HZ) -> Array:
    """New absolute controls after an increment action (rate-limited, clipped)."""
    out = controls + action * (RATE / control_hz)
    return np.minimum(np.maximum(out, -1.0), 1.0)


def increment_from_absolute(
    target: ArrayLike, controls: ArrayLike, control_hz: float = CONTROL_HZ
) -> Array:
    """The action that moves ``controls`` toward absolute inputs ``target`` (clipped).

    Examples
    --------
    >>> increment_from_absolute([0.05, 1.0, -1.0], NEUTRAL)
    array([0.53333333, 1.        , 0.        ])
    """
    a = (np.asarray(target, float) - np.asarray(controls, float)) * (control_hz / RATE)
    return np.minimum(np.maximum(a, -1.0), 1.0)


def absolute_from_increment(
    action: ArrayLike, controls: ArrayLike, control_hz: float = CONTROL_HZ
) -> Array:
    """The absolute inputs that an increment action produces from ``controls``."""
    return apply_increment(np.asarray(controls, float), np.asarray(action, float), control_hz)


def pedal_fraction(pedal: Array) -> Array:
    """Pedal position in [-1, 1] as a pressed fraction in [0, 1]."""
    return 0.5 * (pedal + 1.0)

"""Layout of the paper's 133-value observation (appendix table "Observation").

Twenty-eight per-step values are stacked over the last four control steps
(newest first: indices 0-27 are step t, 28-55 step t-1, 56-83 t-2, 84-111 t-3),
followed by 21 values of the current step only. Every value is divided by the
scale in ``OBS_SCALE``: multiply by it to get the physical unit in ``OBS_UNITS``.
docs/observation.md lists every index.
"""

from __future__ import annotations

import numpy as np

N_STACK = 4
N_RAYS = 11
N_CURVATURE = 12
#: Ray directions relative to the car's heading (degrees, + = left).
RAY_ANGLES_DEG = np.array([-90.0, -60.0, -40.0, -25.0, -10.0, 0.0, 10.0, 25.0, 40.0, 60.0, 90.0])
RAY_RANGE = 100.0
#: Look-ahead distances of the curvature samples (m).
CURVATURE_AHEAD = 10.0 * np.arange(1, N_CURVATURE + 1)
#: Opponent distance reported when there is no opponent (or it is farther).
OPPONENT_RANGE = 200.0

# (name, count, scale, unit)
FRAME_FIELDS: tuple[tuple[str, int, float, str], ...] = (
    ("speed", 1, 50.0, "m/s"),
    ("gap_to_reference", 1, 10.0, "m, + = left of the reference path"),
    ("force_feedback", 1, 1.0, "front lateral force / front grip, [-1, 1]"),
    ("rpm", 1, 10000.0, "1/min"),
    ("accel_long", 1, 10.0, "m/s^2, body frame"),
    ("accel_lat", 1, 10.0, "m/s^2, body frame, + = left"),
    ("gear", 1, 6.0, "gear number 1-6"),
    ("yaw_rate", 1, 1.0, "rad/s, + = left"),
    ("velocity_long", 1, 50.0, "m/s, body frame"),
    ("velocity_lat", 1, 50.0, "m/s, body frame, + = left"),
    ("slip_angle_fl", 1, 0.2, "rad"),
    ("slip_angle_fr", 1, 0.2, "rad"),
    ("slip_angle_rl", 1, 0.2, "rad"),
    ("slip_angle_rr", 1, 0.2, "rad"),
    ("ray", N_RAYS, RAY_RANGE, "m to the track edge along the ray"),
    ("steer", 1, 1.0, "[-1, 1], + = left"),
    ("throttle", 1, 1.0, "[-1, 1], -1 = released"),
    ("brake", 1, 1.0, "[-1, 1], -1 = released"),
)
CURRENT_FIELDS: tuple[tuple[str, int, float, str], ...] = (
    ("out_of_track", 1, 1.0, "share of the four wheels beyond an edge, 0-1"),
    ("curvature_ahead", N_CURVATURE, 0.05, "1/m of the centre line, + = left"),
    ("heading_error", 1, np.pi, "rad, car yaw minus reference-path direction"),
    ("yaw", 1, np.pi, "rad, world frame"),
    ("opponent_distance", 1, 100.0, "m, centre to centre (capped at 200)"),
    ("opponent_direction", 1, np.pi, "rad, bearing of the opponent from the car's heading"),
    ("opponent_speed", 1, 50.0, "m/s"),
    ("opponent_heading", 1, np.pi, "rad, opponent yaw minus ego yaw"),
    ("opponent_yaw", 1, np.pi, "rad, world frame"),
    ("opponent_brake", 1, 1.0, "pressed fraction 0-1"),
)


def _expand(fields, suffix: str) -> tuple[list[str], list[float], list[str]]:
    names, scales, units = [], [], []
    for name, count, scale, unit in fields:
        for k in range(count):
            label = name if count == 1 else f"{name}_{k}"
            names.append(label + suffix)
            scales.append(scale)
            units.append(unit)
    return names, scales, units


FRAME_SIZE = sum(c for _, c, _, _ in FRAME_FIELDS)
_names: list[str] = []
_scales: list[float] = []
_units: list[str] = []
for lag in range(N_STACK):
    n, s, u = _expand(FRAME_FIELDS, "" if lag == 0 else f"[t-{lag}]")
    _names += n
    _scales += s
    _units += u
n, s, u = _expand(CURRENT_FIELDS, "")
_names += n
_scales += s
_units += u

OBS_NAMES: tuple[str, ...] = tuple(_names)
OBS_SCALE = np.array(_scales)
OBS_UNITS: tuple[str, ...] = tuple(_units)
OBS_DIM = len(OBS_NAMES)
FRAME_SCALE = OBS_SCALE[:FRAME_SIZE]
CURRENT_SCALE = OBS_SCALE[N_STACK * FRAME_SIZE :]
assert OBS_DIM == 133, OBS_DIM


def _positions(fields: tuple[tuple[str, int, float, str], ...]) -> dict[str, int | slice]:
    """Each field's column in its block: an index for one value, a slice for several."""
    out: dict[str, int | slice] = {}
    start = 0
    for name, count, _, _ in fields:
        out[name] = start if count == 1 else slice(start, start + count)
        start += count
    return out


#: Column of each per-step field in one frame (28 values), by the names of docs/observation.md.
FRAME_COLUMNS: dict[str, int | slice] = _positions(FRAME_FIELDS)
#: Column of each current-step field in the last 21 values, by name.
CURRENT_COLUMNS: dict[str, int | slice] = _positions(CURRENT_FIELDS)


def index(name: str) -> int:
    """Index of a named observation value, e.g. ``index("speed")`` or ``index("ray_5[t-1]")``."""
    return OBS_NAMES.index(name)


def physical(obs: np.ndarray) -> np.ndarray:
    """Observation(s) in physical units (undo the scaling)."""
    return np.asarray(obs) * OBS_SCALE

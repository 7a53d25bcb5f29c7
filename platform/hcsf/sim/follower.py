"""Line following for many cars at once: pure-pursuit steering and speed tracking.

The scripted expert, the opponents and the synthetic drivers all steer with this;
they differ in which offset and speed they aim for and in what they add on top.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from hcsf.sim import kernels
from hcsf.sim.raceline import RacingLine
from hcsf.sim.track import Array


@dataclass(frozen=True)
class FollowerGains:
    """Tuning of the line follower (SI units)."""

    feedforward_time: float = 0.15  # s: where the curvature feedforward is read
    heading_gain: float = 0.9
    lateral_gain: float = 4.0  # Stanley gain (1/s)
    drift_lift: float = 0.4  # throttle lifted per metre of lateral error
    speed_preview: float = 0.25  # s: how far ahead the speed target is read
    throttle_gain: float = 0.5  # pressed fraction per m/s below target
    throttle_hold: float = 0.35  # fraction that holds speed
    brake_gain: float = 0.3  # pressed fraction per m/s above target
    brake_deadband: float = 0.8  # m/s above target before braking
    yaw_damping: float = 0.08  # steer per rad/s of yaw-rate error
    lock_throttle: float = 1.3  # throttle is capped at lock_throttle - |steer|


@dataclass
class CarView:
    """What a controller sees of N cars (arrays of shape (N,)); see ``BatchedRaceCore.view``."""

    x: Array
    y: Array
    yaw: Array
    speed: Array
    vx: Array
    vy: Array
    yaw_rate: Array
    s: Array
    n: Array
    heading_error: Array
    steer: Array
    throttle: Array
    brake: Array
    wheelbase: Array
    max_steer: Array
    time: Array  # seconds since the episode started
    opp_ds: Array  # opponent arc length minus own (m, wrapped to +-L/2); +inf without one
    opp_n: Array  # opponent lateral offset (m)
    opp_speed: Array


def follow(
    line: RacingLine,
    view: CarView,
    offset_delta: Array | float = 0.0,
    speed_scale: Array | float = 1.0,
    speed_cap: Array | None = None,
    gains: FollowerGains = FollowerGains(),
    brake_late: Array | float = 0.0,
) -> Array:
    """Absolute inputs (N, 3) that track ``line`` shifted by ``offset_delta`` at a scaled speed.

    Parameters
    ----------
    line : racing line with its speed profile.
    view : the cars' state.
    offset_delta : lateral shift of the aimed-at line (m, + = left).
    speed_scale : share of the profile speed to aim for.
    speed_cap : optional per-car speed ceiling (m/s), e.g. behind a slower car.
    gains : controller tuning.
    brake_late : metres by which the speed target is read late (a missed braking point).

    The law: steering = curvature feedforward read ``feedforward_time`` ahead, plus a
    Stanley correction of heading and lateral error, less yaw-rate damping; the speed
    target is the profile read ``speed_preview`` ahead (and ``brake_late`` metres late),
    scaled and capped; throttle holds and tracks it, is cut above it, fed in as the
    wheel straightens and lifted when the car drifts off the line; the brake presses
    in proportion beyond a dead band. The loop over cars is ``kernels.follow_line``.
    """
    k = view.s.shape[0]
    aims = np.empty((4, k))
    aims[0], aims[1], aims[3] = offset_delta, speed_scale, brake_late
    aims[2] = np.inf if speed_cap is None else speed_cap
    return follow_rows(line, car_rows(view), aims, gains)


def car_rows(view: CarView) -> Array:
    """The (7, N) matrix of what the line follower reads (see ``kernels.follow_line``)."""
    cars = np.empty((7, view.s.shape[0]))
    cars[0], cars[1], cars[2], cars[3] = view.s, view.speed, view.yaw, view.n
    cars[4], cars[5], cars[6] = view.yaw_rate, view.wheelbase, view.max_steer
    return cars


def follow_rows(line: RacingLine, cars: Array, aims: Array, gains: FollowerGains) -> Array:
    """``follow`` on matrices: ``cars`` (7, N) from ``car_rows``, ``aims`` (4, N).

    Rows of ``aims``: offset shift (m), speed scale, speed cap (m/s, inf = none) and
    late-braking distance (m).
    """
    track = line.track
    out = np.empty((cars.shape[1], 3))
    kernels.follow_line(
        line.curvature,
        line.heading,
        line.offset,
        line.speed,
        track.wl,
        track.wr,
        track.ds,
        track.length,
        line.edge_margin,
        _gain_vector(gains),
        cars,
        aims,
        out,
    )
    return out


@lru_cache(maxsize=32)
def _gain_vector(gains: FollowerGains) -> Array:
    """The gains in the order of ``kernels.GAIN_NAMES``."""
    return np.array([getattr(gains, name) for name in kernels.GAIN_NAMES])

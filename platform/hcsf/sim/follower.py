"""Line following for many cars at once: pure-pursuit steering and speed tracking.

The scripted expert, the opponents and the synthetic drivers all steer with this;
they differ in which offset and speed they aim for and in what they add on top.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
    """
    track = line.track
    v = view.speed
    # Feedforward from the line's curvature a little ahead, plus a Stanley correction
    # of heading and lateral error (more precise than pure pursuit, which cuts corners).
    s_ff = view.s + gains.feedforward_time * v
    kappa = track.sample(line.curvature, s_ff)
    i = track.index_of(view.s + 0.1 * v)
    heading_err = (line.heading[i] - view.yaw + np.pi) % (2.0 * np.pi) - np.pi
    # The shifted line is kept inside the edges (less the line's own margin).
    wl, wr = track.widths_at(view.s)
    aim = np.clip(
        line.offset_at(view.s) + offset_delta, -wr + line.edge_margin, wl - line.edge_margin
    )
    lateral_err = aim - view.n
    delta = (
        np.arctan(view.wheelbase * kappa)
        + gains.heading_gain * heading_err
        + np.arctan(gains.lateral_gain * lateral_err / (v + 5.0))
    )
    steer = delta / view.max_steer - gains.yaw_damping * (view.yaw_rate - v * kappa)
    v_target = line.speed_at(view.s + gains.speed_preview * v + 2.0 - brake_late) * speed_scale
    if speed_cap is not None:
        v_target = np.minimum(v_target, speed_cap)
    err = v_target - v
    throttle = np.clip(gains.throttle_hold + gains.throttle_gain * err, 0.0, 1.0)
    throttle = np.where(err < -0.3, 0.0, throttle)
    # Feed the throttle in as the wheel straightens: no power oversteer at full lock.
    throttle = throttle * np.clip(gains.lock_throttle - np.abs(steer), 0.15, 1.0)
    # Lift when the car drifts off the line: a wide exit needs grip for turning.
    lift = gains.drift_lift * np.abs(lateral_err) * np.minimum(v / 20.0, 1.0)
    throttle = throttle * np.clip(1.0 - lift, 0.0, 1.0)
    brake = np.clip(gains.brake_gain * (-err - gains.brake_deadband), 0.0, 1.0)
    return np.column_stack([np.clip(steer, -1.0, 1.0), 2.0 * throttle - 1.0, 2.0 * brake - 1.0])

"""The embedded rig: one ego car of the embedded simulator with its default opponent.

A thin layer over ``BatchedRaceCore`` with one environment: ``apply`` is one 30 Hz
step of the core, ``reset`` is the core's reset at the closest reference point. It
never sleeps and draws nothing at random but through the core's seeded generator, so
a simulated session on a virtual clock is repeatable bit for bit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hcsf.rig.base import Pose, RigState, Telemetry
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.follower import CarView
from hcsf.sim.raceline import RacingLine
from hcsf.sim.track import Track
from hcsf.sim.track_io import default_circuit


def session_config() -> CoreConfig:
    """The core's defaults (GT3 ego, one roadster opponent) without episode truncation."""
    return CoreConfig(max_episode_steps=None)


class EmbeddedRig:
    """One GT3 on a track (default: the shipped circuit) with the default opponent.

    Parameters
    ----------
    track : the circuit (default ``default_circuit()``).
    seed : seed of the core (the opponent's start gap).
    config : race configuration (default ``session_config()``: no truncation; the
        session runner decides how long a session lasts).
    start_s : arc length (m) of the first start; 0 = the start line.

    Examples
    --------
    >>> rig = EmbeddedRig(seed=0)
    >>> state = rig.observe()
    >>> state.obs.shape
    (133,)
    >>> rig.apply([0.0, 1.0, -1.0])
    >>> rig.observe().seq > state.seq
    True
    """

    def __init__(
        self,
        track: Track | None = None,
        *,
        seed: int | None = None,
        config: CoreConfig | None = None,
        start_s: float = 0.0,
    ) -> None:
        self.core = BatchedRaceCore(track or default_circuit(), 1, config or session_config(), seed)
        self.control_hz = self.core.config.control_hz
        self._seq = 0
        self._closed = False
        obs = self.core.reset(seed=seed, start_s=start_s)
        self._state = self._resting_state(obs)

    @property
    def line(self) -> RacingLine:
        """The reference path (the paper's colour-coded racing line), for drivers and views."""
        return self.core.line

    @property
    def track(self) -> Track:
        """The circuit."""
        return self.core.track

    def observe(self) -> RigState:
        """The state after the last ``apply`` (or the last reset)."""
        self._check_open()
        return self._state

    def apply(self, action: ArrayLike) -> None:
        """Step the simulator by one control step with this increment (NaN refused)."""
        self._check_open()
        obs, _, _, _, info = self.core.step(np.asarray(action, float)[None, :])
        self._seq += 1
        last = float(info["last_lap_time"][0])
        self._state = RigState(
            obs=obs[0].astype(np.float32),
            seq=self._seq,
            time=float(info["time"][0]),
            margin=float(info["margin"][0]),
            edge_distance=float(info["edge_distance"][0]),
            opponent_distance=float(info["opponent_distance"][0]),
            speed=float(info["speed"][0]),
            lap=int(info["lap"][0]),
            lap_time=float(info["lap_time"][0]),
            last_lap_time=None if np.isnan(last) else last,
            lap_completed=bool(info["lap_completed"][0]),
            progress=float(info["nsp"][0]),
            failure=bool(info["failure"][0]),
            collision=bool(info["collision"][0]),
            out_of_track=bool(info["out_of_track"][0]),
            stationary=bool(info["stationary"][0]),
            controls=info["controls"][0].copy(),
        )

    def reset(self) -> RigState:
        """Put the car at rest on the closest point of the reference path (opponent drives on)."""
        self._check_open()
        self.core.reset_envs(np.array([0]))
        self._state = self._resting_state(self.core.observe())
        return self._state

    def telemetry(self) -> Telemetry:
        """Pose, speed, controls, margin, laps and the nearest opponent's pose.

        The runner reads it every tick (the recorded position), so it reads the core's state
        rows once and skips the nearest-opponent search when there is only one opponent.
        """
        self._check_open()
        core, state = self.core, self._state
        data = core.state.data  # rows x, y, yaw, vx, vy, ... (VehicleState.names)
        opponent, opponent_speed = None, None
        if core.m:
            if core.m == 1:
                j = 1
            else:
                x, y = data[0], data[1]
                rows = np.arange(core.n, core.k)
                j = rows[np.argmin(np.hypot(x[rows] - x[0], y[rows] - y[0]))]
            opponent = Pose(float(data[0, j]), float(data[1, j]), float(data[2, j]))
            opponent_speed = float(np.hypot(data[3, j], data[4, j]))
        c = state.controls
        return Telemetry(
            seq=state.seq,
            time=state.time,
            pose=Pose(float(data[0, 0]), float(data[1, 0]), float(data[2, 0])),
            speed=state.speed,
            controls=(float(c[0]), float(c[1]), float(c[2])),
            margin=state.margin,
            lap=state.lap,
            lap_time=state.lap_time,
            progress=state.progress,
            opponent=opponent,
            opponent_speed=opponent_speed,
        )

    def car_view(self) -> CarView:
        """What a synthetic driver sees of the ego car (``SyntheticInput`` reads it)."""
        return self.core.view()

    def close(self) -> None:
        """Nothing to release but the arrays; further calls raise."""
        self._closed = True

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the embedded rig is closed")

    def _resting_state(self, obs: np.ndarray) -> RigState:
        """The state of a car just placed (no step produced it, so no step's info)."""
        core = self.core
        edge, gap = (float(v[0]) for v in core.margin_terms())
        margin = min(edge, gap)
        self._seq += 1
        last = float(core.last_lap_time[0])
        return RigState(
            obs=obs[0].astype(np.float32),
            seq=self._seq,
            time=float(core.time[0]),
            margin=margin,
            edge_distance=edge,
            opponent_distance=gap,
            speed=float(core.state.speed[0]),
            lap=int(core.lap[0]),
            lap_time=float(core.time[0] - core.lap_start[0]),
            last_lap_time=None if np.isnan(last) else last,
            lap_completed=False,
            progress=float(core.track.normalized_position(core.s[0])),
            failure=margin < 0.0,
            collision=gap < 0.0,
            out_of_track=edge < 0.0,
            stationary=False,
            controls=core.controls[0].copy(),
        )

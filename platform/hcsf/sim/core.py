"""The batched simulator core: N environments, each an ego car and M opponents.

One call to ``step`` advances every car by one 30 Hz control step (four 120 Hz
physics substeps), projects every car on the track, computes the paper's
observation and safety margin for every ego car, and reports failures. Nothing
loops over cars in Python: the rest is vectorised numpy, and the physics, ray
marching and track lookups are compiled loops (hcsf.sim.kernels).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hcsf.sim import kernels
from hcsf.sim import observation as ob
from hcsf.sim.controls import NEUTRAL, RATE, apply_increment, check_action, pedal_fraction
from hcsf.sim.follower import CarView
from hcsf.sim.opponent import OpponentStyle, opponent_inputs
from hcsf.sim.raceline import RacingLine, compute_racing_line
from hcsf.sim.track import Array, Track
from hcsf.sim.vehicle import (
    GT3,
    ROADSTER,
    ParamTable,
    VehicleParams,
    VehicleState,
    substep,
    wheel_slip_angles,
)

#: Slowest physics rate the vehicle model is stable at (Hz).
MIN_PHYSICS_HZ = 120.0
#: A reset point within this distance behind an opponent (m) is too close to start at.
RESET_CLEAR_AHEAD_M = 15.0
#: ... and so is one inside the distance an opponent needs to stop at this deceleration (m/s²).
RESET_OPPONENT_DECEL = 6.0
#: An ego whose reset point is too close starts this far behind that opponent instead (m).
RESET_BEHIND_M = 20.0
#: A car farther than this from the centre line (m) is projected on the track globally.
LOST_LATERAL_M = 40.0
#: An opponent farther than this beyond a track edge (m) is put back on its line.
OPPONENT_LOST_EDGE_M = 1.0
#: Sphere-tracing steps per ray (enough to reach ``RAY_RANGE`` along the straights).
RAY_MARCH_ITERATIONS = 16

_F, _C = ob.FRAME_COLUMNS, ob.CURRENT_COLUMNS
#: ``VehicleState`` rows copied into a frame, in the frame's column order from ``force_feedback``.
_FRAME_STATE_ROWS = np.array([9, 10, 7, 8, 6, 5, 3, 4])  # fy_front rpm ax ay gear r vx vy
_FRAME_STATE = slice(_F["force_feedback"], _F["velocity_lat"] + 1)
_FRAME_SLIPS = slice(_F["slip_angle_fl"], _F["slip_angle_rr"] + 1)
_FRAME_CONTROLS = slice(_F["steer"], _F["brake"] + 1)
#: Angle columns of the current-step values, wrapped into [-pi, pi) together.
_CURRENT_ANGLES = np.array(
    [_C[k] for k in ("heading_error", "yaw", "opponent_direction", "opponent_heading",
                     "opponent_yaw")]
)  # fmt: skip


@dataclass(frozen=True)
class CoreConfig:
    """Configuration of a batched race (defaults follow the paper's setup)."""

    n_opponents: int = 1
    ego: VehicleParams = GT3
    opponent: VehicleParams = ROADSTER
    opponent_style: OpponentStyle = field(default_factory=OpponentStyle)
    control_hz: float = 30.0
    substeps: int = 4  # physics at control_hz * substeps (120 Hz)
    opponent_start_gap: tuple[float, float] = (40.0, 90.0)  # m ahead of the ego at reset
    opponent_spacing: float = 35.0  # m between several opponents
    stationary_speed: float = 1.0  # m/s
    stationary_seconds: float = 10.0
    max_episode_steps: int | None = 9000  # 5 minutes; None = never truncate
    line_grip: float = 0.95  # share of the tyre limit in the racing-line speed profile
    reward_c1: float = 1.0 / 12.0  # paper's nominal reward v/c2 (1 - c1 d_gap)
    reward_c2: float = 300.0

    def __post_init__(self) -> None:
        if self.n_opponents < 0:
            raise ValueError("n_opponents must be >= 0")
        if self.control_hz * self.substeps < MIN_PHYSICS_HZ:
            raise ValueError(f"physics must run at {MIN_PHYSICS_HZ:g} Hz or faster")


def racing_line(track: Track, car: VehicleParams, grip: float) -> RacingLine:
    """Racing line of a car on a track, computed once per (track, car, grip)."""
    key = (car, grip)
    if key not in track.line_cache:
        track.line_cache[key] = compute_racing_line(track, car, grip=grip)
    return track.line_cache[key]


def wrap_angle(a: Array) -> Array:
    """Angle wrapped into [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class BatchedRaceCore:
    """N racing environments stepped together.

    Parameters
    ----------
    track : the circuit.
    n_envs : number of environments (ego cars).
    config : race configuration.
    seed : seed of the core's random generator (opponent start gaps).

    Examples
    --------
    >>> from hcsf.sim.track_io import default_circuit
    >>> core = BatchedRaceCore(default_circuit(), n_envs=4, seed=0)
    >>> obs = core.reset()
    >>> obs.shape
    (4, 133)
    >>> obs, reward, terminated, truncated, info = core.step(np.zeros((4, 3)))
    """

    def __init__(
        self,
        track: Track,
        n_envs: int,
        config: CoreConfig | None = None,
        seed: int | None = None,
    ) -> None:
        if n_envs < 1:
            raise ValueError("n_envs must be >= 1")
        self.track = track
        self.config = config or CoreConfig()
        cfg = self.config
        self.n, self.m = n_envs, cfg.n_opponents
        self.k = self.n * (1 + self.m)
        self.params = ParamTable([cfg.ego] * self.n + [cfg.opponent] * (self.n * self.m))
        self.ego_params = ParamTable([cfg.ego] * self.n)
        self.line = racing_line(track, cfg.ego, cfg.line_grip)
        self.opp_line = racing_line(track, cfg.opponent, cfg.line_grip)
        self.dt = 1.0 / (cfg.control_hz * cfg.substeps)
        self.rng = np.random.default_rng(seed)
        self.state = VehicleState(self.k)
        self.controls = np.tile(NEUTRAL, (self.k, 1))
        self.idx = np.zeros(self.k, np.int64)
        self.s = np.zeros(self.k)
        self.n_lat = np.zeros(self.k)
        self.history = np.zeros((self.n, ob.N_STACK, ob.FRAME_SIZE))
        self.steps = np.zeros(self.n, np.int64)
        self.still = np.zeros(self.n, np.int64)
        self.lap = np.zeros(self.n, np.int64)
        self.lap_start = np.zeros(self.n)
        self.progress = np.zeros(self.n)  # unwrapped distance along the lap since reset (m)
        self.last_lap_time = np.full(self.n, np.nan)
        self.lap_failures = np.zeros(self.n, np.int64)
        self.failures = np.zeros(self.n, np.int64)
        self.time = np.zeros(self.n)
        self._ray_angles = np.radians(ob.RAY_ANGLES_DEG)[None, :]
        self._ego = np.arange(self.n)
        self._opp = np.arange(self.n, self.k)
        self._opp_ego = np.repeat(self._ego, self.m)  # each opponent's ego car
        self._half = np.ascontiguousarray(
            np.column_stack([0.5 * self.params.body_length, 0.5 * self.params.body_width])
        )

    # ----------------------------------------------------------------- resets
    def reset(
        self,
        seed: int | None = None,
        start_s: ArrayLike | None = None,
        opponent_gap: ArrayLike | None = None,
    ) -> Array:
        """Put every environment at its start: ego at rest on the line, opponents ahead.

        The first opponent starts ``opponent_gap`` metres ahead (one value, or one per
        environment); by default each environment draws it from ``opponent_start_gap``.
        """
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        s0 = np.zeros(self.n) if start_s is None else np.broadcast_to(start_s, (self.n,))
        self.steps[:] = 0
        self.time[:] = 0.0
        self.lap[:] = 0
        self.lap_start[:] = 0.0
        self.progress[:] = 0.0
        self.last_lap_time[:] = np.nan
        self.failures[:] = 0
        self.lap_failures[:] = 0
        self._place(self._ego, np.asarray(s0, float), self.line)
        if self.m:
            lo, hi = self.config.opponent_start_gap
            gap = self.rng.uniform(lo, hi, self.n)  # drawn either way: the same stream after
            if opponent_gap is not None:
                gap = np.broadcast_to(np.asarray(opponent_gap, float), (self.n,))
                if not (np.isfinite(gap).all() and (gap > 0).all()):
                    raise ValueError(f"opponent_gap must be finite metres > 0, got {gap}")
            ahead = gap[:, None] + self.config.opponent_spacing * np.arange(self.m)[None, :]
            self._place(self._opp, (s0[:, None] + ahead).ravel(), self.opp_line)
        self._project(global_search=True)
        frame = self._frame()
        self.history[:] = frame[:, None, :]
        self.still[:] = 0
        return self.observe()

    def reset_envs(self, envs: ArrayLike) -> None:
        """Reset egos of ``envs`` at rest on the closest point of the reference path.

        Opponents keep driving; if one is within 15 m ahead of that point, or behind it
        within its stopping distance, the ego starts 20 m behind that opponent instead
        (``RESET_CLEAR_AHEAD_M``, ``RESET_OPPONENT_DECEL``, ``RESET_BEHIND_M``).
        """
        envs = np.asarray(envs, np.int64)
        if envs.size == 0:
            return
        s = self.s[envs].copy()
        if self.m:
            opp_s = self.s[self.n :].reshape(self.n, self.m)[envs]
            opp_v = self.state.speed[self.n :].reshape(self.n, self.m)[envs]
            # Clear of every opponent: not within RESET_CLEAR_AHEAD_M ahead of one, nor inside
            # the distance it needs to stop behind; otherwise start RESET_BEHIND_M behind it.
            reach = opp_v**2 / (2.0 * RESET_OPPONENT_DECEL) + RESET_CLEAR_AHEAD_M
            for _ in range(2 * self.m):
                d = self._wrapped_ds(opp_s, s[:, None])  # + = opponent ahead
                clash = (d > -reach) & (d < RESET_CLEAR_AHEAD_M)
                j = np.argmax(clash, axis=1)
                rows = np.arange(envs.size)
                s = np.where(clash.any(axis=1), opp_s[rows, j] - RESET_BEHIND_M, s)
        old_s = self.s[envs].copy()
        self._place(envs, self.track.wrap_s(s), self.line)
        self.progress[envs] += self._wrapped_ds(self.s[envs], old_s)
        self._project()
        frame = self._frame()
        self.history[envs] = frame[envs][:, None, :]
        self.still[envs] = 0
        self.steps[envs] = 0

    # -------------------------------------------------------------- snapshots
    #: Per-vehicle arrays (ego and opponents) and per-environment arrays of the race state.
    _VEHICLE_ARRAYS = ("controls", "idx", "s", "n_lat")
    _ENV_ARRAYS = (
        "history",
        "steps",
        "still",
        "lap",
        "lap_start",
        "progress",
        "last_lap_time",
        "lap_failures",
        "failures",
        "time",
    )

    def _vehicle_rows(self, envs: NDArray[np.int64]) -> NDArray[np.int64]:
        """(len(envs), 1 + m) rows of each environment's ego and its opponents."""
        opp = self.n + envs[:, None] * self.m + np.arange(self.m)[None, :]
        return np.concatenate([envs[:, None], opp], axis=1)

    def snapshot(self, envs: ArrayLike) -> dict[str, np.ndarray]:
        """Copies of everything that decides how environments ``envs`` go on.

        ``restore`` puts them into any environments of a core on the same track with the
        same number of opponents, so a state can be replayed under several policies.
        """
        envs = np.asarray(envs, np.int64)
        rows = self._vehicle_rows(envs)
        snap = {f"state.{k}": getattr(self.state, k)[rows].copy() for k in VehicleState.names}
        snap.update({k: getattr(self, k)[rows].copy() for k in self._VEHICLE_ARRAYS})
        snap.update({k: getattr(self, k)[envs].copy() for k in self._ENV_ARRAYS})
        return snap

    def restore(self, envs: ArrayLike, snap: dict[str, np.ndarray]) -> None:
        """Put a ``snapshot`` (one entry per environment of ``envs``) into ``envs``."""
        envs = np.asarray(envs, np.int64)
        rows = self._vehicle_rows(envs)
        if snap["s"].shape != rows.shape:
            raise ValueError(
                f"snapshot holds {snap['s'].shape} cars, environments need {rows.shape}"
            )
        for k in VehicleState.names:
            getattr(self.state, k)[rows] = snap[f"state.{k}"]
        for k in self._VEHICLE_ARRAYS:
            getattr(self, k)[rows] = snap[k]
        for k in self._ENV_ARRAYS:
            getattr(self, k)[envs] = snap[k]

    def _wrapped_ds(self, s: Array, prev: Array) -> Array:
        half = self.track.length / 2
        return (s - prev + half) % self.track.length - half

    def _place(self, rows: NDArray[np.int64], s: Array, line: RacingLine) -> None:
        """Put cars at rest on a racing line at arc lengths ``s``, heading along it."""
        s = self.track.wrap_s(s)
        n = line.offset_at(s)
        x, y = self.track.to_xy(s, n)
        yaw = line.heading[self.track.index_of(s)]
        self.state.place(rows, x, y, yaw)
        self.controls[rows] = NEUTRAL
        self.s[rows], self.n_lat[rows] = s, n
        self.idx[rows] = self.track.index_of(s)

    # ------------------------------------------------------------------- step
    def step(
        self, action: ArrayLike
    ) -> tuple[Array, Array, NDArray[np.bool_], NDArray[np.bool_], dict[str, np.ndarray]]:
        """Advance all environments by one control step.

        Parameters
        ----------
        action : (N, 3) increments of [steer, throttle, brake] in [-1, 1]; values
            outside are clipped, NaN is refused with ValueError before anything moves.

        Returns
        -------
        obs (N, 133), reward (N,), terminated (N,), truncated (N,), info (dict of (N,) arrays).
        Terminated environments are not reset here: call ``reset_envs``.
        """
        a = check_action(action, self.n)
        self.controls[: self.n] = apply_increment(
            self.controls[: self.n], a, self.config.control_hz
        )
        if self.m:
            target = opponent_inputs(
                self.opp_line, *self._opponent_rows(), self.config.opponent_style
            )
            wanted = (target - self.controls[self.n :]) * (self.config.control_hz / RATE)
            self.controls[self.n :] = apply_increment(
                self.controls[self.n :],
                np.minimum(np.maximum(wanted, -1.0), 1.0),
                self.config.control_hz,
            )
        steer = self.controls[:, 0]
        throttle = pedal_fraction(self.controls[:, 1])
        brake = pedal_fraction(self.controls[:, 2])
        substep(self.state, self.params, steer, throttle, brake, self.dt, self.config.substeps)
        prev_s = self.s[: self.n].copy()
        self._project()
        self.steps += 1
        self.time += 1.0 / self.config.control_hz
        # Computed once a step and shared: every car's edge distance (the egos' margins, the
        # opponents' lost check), the opponent relations, each ego's speed and line gap.
        edge = self.track.edge_distance(self.s, self.n_lat)
        self._reset_lost_opponents(edge)
        relations = self._opponent_relations() if self.m else None
        n = self.n
        speed = np.hypot(self.state.vx[:n], self.state.vy[:n])
        gap_ref = self.n_lat[:n] - self.line.offset_at(self.s[:n])
        frame = self._frame(speed, gap_ref)
        self.history[:, 1:] = self.history[:, :-1]
        self.history[:, 0] = frame
        obs = self._observe(relations)
        info = self._info(prev_s, edge[:n], relations, speed, gap_ref)
        speed = info["speed"]
        self.still = np.where(speed < self.config.stationary_speed, self.still + 1, 0)
        stationary = self.still >= self.config.stationary_seconds * self.config.control_hz
        failure = info["margin"] < 0.0
        self.failures += failure
        self.lap_failures += failure
        terminated = failure | stationary
        limit = self.config.max_episode_steps
        truncated = (self.steps >= limit) & ~terminated if limit else np.zeros(self.n, bool)
        info["failure"] = failure
        info["stationary"] = stationary
        cfg = self.config
        gap = np.abs(info["gap_to_reference"])
        reward = speed / cfg.reward_c2 * (1.0 - cfg.reward_c1 * gap)
        return obs, reward, terminated, truncated, info

    # -------------------------------------------------------------- internals
    def _project(self, global_search: bool = False) -> None:
        st = self.state
        p = self.track.project(st.x, st.y, guess=None if global_search else self.idx)
        self.idx, self.s, self.n_lat = p.index, p.s, p.n
        # A car far off the track (stepped on after a failure) may have outrun the
        # local search: find it again globally.
        if global_search or not (np.abs(p.n) > LOST_LATERAL_M).any():
            return
        lost = np.flatnonzero(np.abs(p.n) > LOST_LATERAL_M)
        if lost.size:
            q = self.track.project(st.x[lost], st.y[lost])
            self.idx[lost], self.s[lost], self.n_lat[lost] = q.index, q.s, q.n

    def _reset_lost_opponents(self, edge: Array | None = None) -> None:
        """An opponent that leaves the track is put back on its line, at rest.

        ``edge``: every car's edge distance (K,), when the caller has it already.
        """
        if not self.m:
            return
        rows = self._opp
        if edge is None:
            edge = self.track.edge_distance(self.s[rows], self.n_lat[rows])
        else:
            edge = edge[rows]
        lost = rows[edge < -OPPONENT_LOST_EDGE_M]
        if lost.size:
            self._place(lost, self.s[lost], self.opp_line)

    def _frame(self, speed: Array | None = None, gap_ref: Array | None = None) -> Array:
        """The 28 per-step values of every ego car, scaled (N, 28).

        ``speed`` and ``gap_ref`` (each ego's speed and gap to the reference path) when the
        caller has them already.
        """
        n = self.n
        st = self.state
        if speed is None:
            speed = np.hypot(st.vx[:n], st.vy[:n])
        if gap_ref is None:
            gap_ref = self.n_lat[:n] - self.line.offset_at(self.s[:n])
        rays = self.track.cast_rays(
            st.x[:n],
            st.y[:n],
            st.yaw[:n, None] + self._ray_angles,
            ob.RAY_RANGE,
            iterations=RAY_MARCH_ITERATIONS,
        )
        slips = wheel_slip_angles(st.vx[:n], st.vy[:n], st.r[:n], self.controls[:n, 0],
                                  self.ego_params)  # fmt: skip
        frame = np.empty((n, ob.FRAME_SIZE))
        frame[:, _F["speed"]] = speed
        frame[:, _F["gap_to_reference"]] = gap_ref
        frame[:, _FRAME_STATE] = st.data[_FRAME_STATE_ROWS, :n].T
        frame[:, _FRAME_SLIPS] = slips
        frame[:, _F["ray"]] = rays
        frame[:, _FRAME_CONTROLS] = self.controls[:n]
        return frame / ob.FRAME_SCALE

    def _nearest_opponent(self) -> tuple[Array, NDArray[np.int64]]:
        """Centre distance (N,) and row of each ego's nearest opponent."""
        return self._opponent_relations()[1:]

    def _opponent_relations(self) -> tuple[Array, Array, NDArray[np.int64]]:
        """Box gap to the nearest opponent box, nearest centre distance and its row (N,)."""
        gap, dist, row = np.empty(self.n), np.empty(self.n), np.empty(self.n, np.int64)
        kernels.opponent_relations(self.state.data, self._half, self.n, self.m, gap, dist, row)
        return gap, dist, row

    def observe(self) -> Array:
        """The (N, 133) observation of every ego car from the current state and history."""
        return self._observe(self._opponent_relations() if self.m else None)

    def _observe(self, relations: tuple[Array, Array, NDArray[np.int64]] | None) -> Array:
        """``observe`` with the opponent relations of the current state (None: no opponents)."""
        n = self.n
        st = self.state
        s = self.s[:n]
        c = _C
        cur = np.zeros((n, len(ob.CURRENT_SCALE)))
        cur[:, c["out_of_track"]] = self._wheels_out()
        ahead = s[:, None] + ob.CURVATURE_AHEAD[None, :]
        cur[:, c["curvature_ahead"]] = self.track.curvature_at(ahead)
        yaw = st.yaw[:n]
        # the angles go in raw and are wrapped together below
        cur[:, c["heading_error"]] = yaw - self.line.heading[self.idx[:n]]
        cur[:, c["yaw"]] = yaw
        if relations is not None:
            _, dist, j = relations
            bearing = np.arctan2(st.y[j] - st.y[:n], st.x[j] - st.x[:n]) - yaw
            cur[:, c["opponent_distance"]] = np.minimum(dist, ob.OPPONENT_RANGE)
            cur[:, c["opponent_direction"]] = bearing
            cur[:, c["opponent_speed"]] = np.hypot(st.vx[j], st.vy[j])
            cur[:, c["opponent_heading"]] = st.yaw[j] - yaw
            cur[:, c["opponent_yaw"]] = st.yaw[j]
            cur[:, c["opponent_brake"]] = pedal_fraction(self.controls[j, 2])
        else:
            cur[:, c["opponent_distance"]] = ob.OPPONENT_RANGE
        cur[:, _CURRENT_ANGLES] = wrap_angle(cur[:, _CURRENT_ANGLES])  # 0 stays 0
        out = np.empty((n, ob.OBS_DIM))
        out[:, : ob.N_STACK * ob.FRAME_SIZE] = self.history.reshape(n, -1)
        out[:, ob.N_STACK * ob.FRAME_SIZE :] = cur / ob.CURRENT_SCALE
        return out

    def _wheels_out(self) -> Array:
        """Share of each ego's four wheels beyond a track edge."""
        n = self.n
        p = self.ego_params
        out = np.empty(n)
        kernels.wheels_out(
            self.state.data, self.n_lat, self.s, self.idx, self.track.heading,
            self.track.wl, self.track.wr, 1.0 / self.track.ds,
            p.lf, p.lr, p.track_width, out,
        )  # fmt: skip
        return out

    def margin_terms(self) -> tuple[Array, Array]:
        """Edge distance and box gap to the nearest opponent (m, (N,) each) of the current state.

        The two terms of the margin as ``step`` reports them, for a state no step produced
        (after ``reset`` or ``reset_envs``); ``inf`` gaps without opponents.
        """
        edge = self.track.edge_distance(self.s[: self.n], self.n_lat[: self.n])
        gap = self._opponent_gap() if self.m else np.full(self.n, np.inf)
        return edge, gap

    def _opponent_gap(self) -> Array:
        """Signed separation (m) of each ego's box from the nearest opponent box (N,).

        Separating-axis measure: the largest gap along the four box axes; it is the
        exact distance for parallel boxes, a lower bound otherwise, and minus the
        penetration depth when the boxes overlap (``kernels.opponent_relations``).
        """
        return self._opponent_relations()[0]

    def _info(
        self,
        prev_s: Array,
        edge: Array,
        relations: tuple[Array, Array, NDArray[np.int64]] | None,
        speed: Array,
        gap_ref: Array,
    ) -> dict[str, np.ndarray]:
        """The step's info from what ``step`` computed of the new state (see ``step``)."""
        n = self.n
        st = self.state
        s, lat = self.s[:n], self.n_lat[:n]
        opp_gap = relations[0] if relations is not None else np.full(n, np.inf)
        margin = np.minimum(edge, opp_gap)
        length = self.track.length
        self.progress += self._wrapped_ds(s, prev_s)
        lap_done = self.progress >= (self.lap + 1) * length
        self.last_lap_time = np.where(lap_done, self.time - self.lap_start, self.last_lap_time)
        lap_clean = lap_done & (self.lap_failures == 0)
        self.lap_start = np.where(lap_done, self.time, self.lap_start)
        self.lap = self.lap + lap_done
        info = {
            "margin": margin,
            "edge_distance": edge,
            "opponent_distance": opp_gap,
            "out_of_track": edge < 0.0,
            "collision": opp_gap < 0.0,
            "x": st.x[:n].copy(),
            "y": st.y[:n].copy(),
            "z": np.zeros(n),
            "yaw": st.yaw[:n].copy(),
            "speed": speed,
            "s": s.copy(),
            "lateral_offset": lat.copy(),
            "gap_to_reference": gap_ref,
            "nsp": self.track.normalized_position(s),
            "lap": self.lap.copy(),
            "lap_time": self.time - self.lap_start,
            "lap_completed": lap_done,
            "lap_clean": lap_clean,
            "last_lap_time": self.last_lap_time.copy(),
            "controls": self.controls[:n].copy(),
            "time": self.time.copy(),
        }
        self.lap_failures = np.where(lap_done, 0, self.lap_failures)
        return info

    # ------------------------------------------------------------------ views
    def view(self) -> CarView:
        """What a driver sees of each ego car (and its nearest opponent)."""
        return self._view(self._ego, self._nearest_rows(), self._ego)

    def _nearest_rows(self) -> NDArray[np.int64] | None:
        if not self.m:
            return None
        return self._nearest_opponent()[1]

    def _opponent_rows(self) -> tuple[Array, Array]:
        """What each opponent reads: its line-follower matrix (7, K) and its ego car (3, K)."""
        st, p = self.state, self.params
        opp, ego = self._opp, self._opp_ego
        cars = np.empty((7, opp.size))
        cars[0], cars[1] = self.s[opp], np.hypot(st.vx[opp], st.vy[opp])
        cars[2], cars[3], cars[4] = st.yaw[opp], self.n_lat[opp], st.r[opp]
        cars[5], cars[6] = p.wheelbase[opp], p.max_steer[opp]
        length = self.track.length
        rel = np.empty((3, opp.size))
        rel[0] = (self.s[ego] - cars[0] + length / 2) % length - length / 2
        rel[1], rel[2] = self.n_lat[ego], np.hypot(st.vx[ego], st.vy[ego])
        return cars, rel

    def _view(
        self, rows: NDArray[np.int64], other: NDArray[np.int64] | None, env: NDArray[np.int64]
    ) -> CarView:
        """State of cars ``rows`` with ``other`` as their opponent; ``env`` = their env index."""
        st = self.state
        p = self.params
        length = self.track.length
        if other is None:
            inf = np.full(rows.size, np.inf)
            opp_ds, opp_n, opp_v = inf, np.zeros(rows.size), np.zeros(rows.size)
        else:
            opp_ds = (self.s[other] - self.s[rows] + length / 2) % length - length / 2
            opp_n = self.n_lat[other]
            opp_v = np.hypot(st.vx[other], st.vy[other])
        # one copy of the cars' state and controls; the fields are rows of these copies
        d = st.data[:, rows]
        x, y, yaw, vx, vy, r = d[0], d[1], d[2], d[3], d[4], d[5]
        controls = self.controls[rows].T.copy()
        return CarView(
            x=x,
            y=y,
            yaw=yaw,
            speed=np.hypot(vx, vy),
            vx=vx,
            vy=vy,
            yaw_rate=r,
            s=self.s[rows],
            n=self.n_lat[rows],
            heading_error=wrap_angle(yaw - self.track.heading[self.idx[rows]]),
            steer=controls[0],
            throttle=controls[1],
            brake=controls[2],
            wheelbase=p.wheelbase[rows],
            max_steer=p.max_steer[rows],
            time=self.time[env],
            opp_ds=opp_ds,
            opp_n=opp_n,
            opp_speed=opp_v,
        )

"""The paper's 133-value observation built from Assetto Corsa's state datagrams.

The plugin gives world-frame values; the rest of the observation (gap to the reference
path, rays to the edges, curvature ahead, heading error, the opponent's relations, the
margin) is computed on the rig's ``Track`` exactly as the embedded simulator computes it,
with the same layout and scales (``hcsf.sim.observation``). How each plugin field is read
is the table ``FIELD_READING`` (docs/rig.md), checked against the plugin's code run with a
stand-in car of known kinematics (tests/rig/test_assetto_plugin.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hcsf.rig.ac_messages import EgoState, OpponentState
from hcsf.sim import kernels
from hcsf.sim import observation as ob
from hcsf.sim.core import wrap_angle
from hcsf.sim.raceline import RacingLine
from hcsf.sim.track import Track
from hcsf.sim.vehicle import VehicleParams

G = 9.80665
KMH = 1.0 / 3.6

#: How the adapter reads the plugin's fields (the simulator's conventions on the left), as
#: ``structures.py`` sends them and the gym's ``ac_env.py`` reads them.
FIELD_READING: dict[str, str] = {
    "x, y": "world_position_x, world_position_y (m; the track plane: AC's z and x)",
    "yaw": "yaw (rad; the plugin sends -heading)",
    "velocity_long, velocity_lat": "local_velocity_x, local_velocity_y (m/s, car frame; AC's local z and x)",
    "yaw_rate": "angular_velocity_y (rad/s about AC's y, which is up)",
    "accel_long, accel_lat": "accelY, accelX (g; AC's AccG z and x) x 9.80665",
    "gear": "actualGear - 1 (AC counts 0 = reverse, 1 = neutral, 2 = first)",
    "rpm": "RPM",
    "force_feedback": "LastFF, clipped to [-1, 1]",
    "slip_angle_*": "SlipAngle_fl/fr/rl/rr (degrees) in radians",
    "out_of_track": "numberOfTyresOut / 4",
    "opponent x, y, yaw": "world_position[0], world_position[1], yaw (the plugin reorders AC's axes)",
    "opponent_speed": "speedKMH / 3.6",
    "opponent_brake": "0 (the opponents' frames carry no brake)",
}


@dataclass(frozen=True)
class AcFrame:
    """One state of the AC car in the simulator's terms, with its stacked observation."""

    obs: np.ndarray  # (133,) float32
    steps: int  # the plugin's counter of this state
    x: float
    y: float
    yaw: float
    speed: float
    vx: float
    vy: float
    yaw_rate: float
    s: float
    n: float
    index: int
    edge_distance: float
    opponent_distance: float
    opponent: OpponentState | None
    opponent_s: float
    opponent_n: float


class ObservationStack:
    """Turns successive ``EgoState`` datagrams into 133-value observations (4-step stack).

    ``reset`` forgets the stack (after a rig reset the next state fills all four slots,
    as the simulator's reset does).
    """

    def __init__(
        self, track: Track, line: RacingLine, ego: VehicleParams, opponent: VehicleParams
    ) -> None:
        self.track = track
        self.line = line
        self._half_ego = (0.5 * ego.body_length, 0.5 * ego.body_width)
        self._half_opp = (0.5 * opponent.body_length, 0.5 * opponent.body_width)
        self._angles = np.radians(ob.RAY_ANGLES_DEG)
        self.reset()

    def warm_up(self) -> None:
        """Build the track's distance grid and compile the kernels once (about a second)."""
        x, y = np.array([self.track.x[0]]), np.array([self.track.y[0]])
        self.track.cast_rays(x, y, self._angles[None, :], ob.RAY_RANGE, 16)
        self.track.project(x, y)

    def reset(self) -> None:
        """Forget the stack and the projection guess."""
        self._history: np.ndarray | None = None
        self._index: int | None = None
        self._opp_index: dict[int, int] = {}

    def update(
        self, state: EgoState, opponents: Sequence[OpponentState], controls: np.ndarray
    ) -> AcFrame:
        """The observation after ``state`` (pushed onto the stack) and the nearest opponent."""
        yaw = state.yaw
        vx, vy = state.local_velocity_x, state.local_velocity_y
        x, y = state.world_position_x, state.world_position_y
        s, n, idx = self._project(x, y, self._index)
        self._index = idx
        track = self.track
        rays = track.cast_rays(
            np.array([x]), np.array([y]), (yaw + self._angles)[None, :], ob.RAY_RANGE, 16
        )[0]
        slips = np.radians(
            [state.SlipAngle_fl, state.SlipAngle_fr, state.SlipAngle_rl, state.SlipAngle_rr]
        )
        frame = np.empty(ob.FRAME_SIZE)
        frame[0] = state.speed
        frame[1] = n - float(self.line.offset_at(s))
        frame[2] = min(max(state.LastFF, -1.0), 1.0)
        frame[3] = state.RPM
        frame[4] = state.accelY * G
        frame[5] = state.accelX * G
        frame[6] = max(state.actualGear - 1, 0)
        frame[7] = state.angular_velocity_y
        frame[8], frame[9] = vx, vy
        frame[10:14] = slips
        frame[14:25] = rays
        frame[25:28] = controls
        frame /= ob.FRAME_SCALE
        if self._history is None:
            self._history = np.tile(frame, (ob.N_STACK, 1))
        else:
            self._history[1:] = self._history[:-1]
            self._history[0] = frame
        cur = np.zeros(len(ob.CURRENT_SCALE))
        cur[0] = state.numberOfTyresOut / 4.0
        cur[1:13] = track.curvature_at(s + ob.CURVATURE_AHEAD)
        cur[13] = wrap_angle(np.array(yaw - self.line.heading[idx]))
        cur[14] = wrap_angle(np.array(yaw))
        nearest, gap, opp_s, opp_n = None, np.inf, np.inf, 0.0
        cur[15] = ob.OPPONENT_RANGE
        if opponents:
            nearest, gap, dist = self._nearest(x, y, yaw, opponents)
            ox, oy = nearest.world_position[0], nearest.world_position[1]
            opp_s, opp_n, self._opp_index[nearest.id] = self._project(
                ox, oy, self._opp_index.get(nearest.id)
            )
            cur[15] = min(dist, ob.OPPONENT_RANGE)
            cur[16] = wrap_angle(np.array(np.arctan2(oy - y, ox - x) - yaw))
            cur[17] = nearest.speedKMH * KMH
            cur[18] = wrap_angle(np.array(nearest.yaw - yaw))
            cur[19] = wrap_angle(np.array(nearest.yaw))
            cur[20] = 0.0
        obs = np.empty(ob.OBS_DIM)
        obs[: ob.N_STACK * ob.FRAME_SIZE] = self._history.ravel()
        obs[ob.N_STACK * ob.FRAME_SIZE :] = cur / ob.CURRENT_SCALE
        return AcFrame(
            obs=obs.astype(np.float32),
            steps=state.steps,
            x=x,
            y=y,
            yaw=yaw,
            speed=state.speed,
            vx=float(vx),
            vy=float(vy),
            yaw_rate=state.angular_velocity_y,
            s=s,
            n=n,
            index=idx,
            edge_distance=float(track.edge_distance(s, n)),
            opponent_distance=float(gap),
            opponent=nearest,
            opponent_s=float(opp_s),
            opponent_n=float(opp_n),
        )

    def _project(self, x: float, y: float, guess: int | None) -> tuple[float, float, int]:
        """Frenet (s, n, index) of a point: local search from ``guess``, global if lost."""
        p = self.track.project(np.array([x]), np.array([y]), guess=guess)
        if guess is not None and abs(float(p.n[0])) > 40.0:
            p = self.track.project(np.array([x]), np.array([y]))
        return float(p.s[0]), float(p.n[0]), int(p.index[0])

    def _nearest(
        self, x: float, y: float, yaw: float, opponents: Sequence[OpponentState]
    ) -> tuple[OpponentState, float, float]:
        """Nearest opponent by centre, the box gap to the nearest box, the centre distance."""
        m = len(opponents)
        data = np.zeros((11, 1 + m))
        data[0, 0], data[1, 0], data[2, 0] = x, y, yaw
        for j, o in enumerate(opponents, start=1):
            data[0, j], data[1, j], data[2, j] = o.world_position[0], o.world_position[1], o.yaw
        half = np.array([self._half_ego] + [self._half_opp] * m)
        gap, dist, row = np.empty(1), np.empty(1), np.empty(1, np.int64)
        kernels.opponent_relations(data, half, 1, m, gap, dist, row)
        return opponents[int(row[0]) - 1], float(gap[0]), float(dist[0])

"""Dynamic single-track vehicle model, batched over cars.

Tyres: Pacejka magic formula for lateral force, with combined slip limited by a
friction ellipse. Longitudinal load transfer, aerodynamic drag and downforce, an
engine torque curve with an automatic gearbox, brakes with a front bias, ABS and
traction control as force limits, and a kinematic blend at low speed so that the
model stays finite at rest and at full lock. All functions take arrays of shape
(K,) for K cars; the substep's loop over cars is compiled (hcsf.sim.kernels).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hcsf.sim import kernels

Array = NDArray[np.float64]

GRAVITY = 9.81
AIR_DENSITY = 1.2
#: Normalised engine torque curve shared by all cars: (rpm / redline, torque / peak).
TORQUE_RPM = np.array([0.0, 0.15, 0.4, 0.7, 0.9, 1.0, 1.03])
TORQUE_FRAC = np.array([0.55, 0.62, 0.92, 1.0, 0.93, 0.85, 0.0])
#: Speeds (m/s) between which the model blends from kinematic to dynamic.
BLEND_LOW, BLEND_HIGH = 1.5, 4.0


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of one car (SI units)."""

    name: str
    mass: float  # kg, with driver
    yaw_inertia: float  # kg m^2
    lf: float  # centre of gravity to front axle (m)
    lr: float  # centre of gravity to rear axle (m)
    cg_height: float  # m
    track_width: float  # m, between wheel centres
    body_length: float  # m, for collisions
    body_width: float  # m
    mu: float  # tyre friction coefficient
    b_front: float  # Pacejka stiffness factors
    b_rear: float
    c_front: float  # Pacejka shape factors: a higher front C loses more grip past the peak,
    c_rear: float  # which makes the car understeer at the limit
    e_curv: float
    front_grip: float  # front friction as a share of mu (understeer balance)
    esc_gain: float  # stability control: yaw-rate correction (1/s), 0 = off
    max_steer: float  # road-wheel angle at full lock (rad)
    torque_peak: float  # N m
    redline: float  # rpm
    gears: tuple[float, ...]
    final_drive: float
    wheel_radius: float  # m
    driveline_eff: float
    brake_force: float  # N, all wheels, pedal fully pressed
    brake_bias: float  # front share
    cda: float  # drag coefficient x area (m^2)
    cla: float  # downforce coefficient x area (m^2)
    aero_balance: float  # front share of downforce
    rolling: float  # rolling resistance coefficient
    abs_limit: float  # braking force cap as a share of mu Fz (ABS), >1 = off
    tc_limit: float  # drive force cap as a share of mu Fz (traction control), >1 = off

    @property
    def wheelbase(self) -> float:
        """Axle-to-axle distance (m)."""
        return self.lf + self.lr


GT3 = VehicleParams(
    name="gt3",
    mass=1320.0,
    yaw_inertia=2000.0,
    lf=1.32,
    lr=1.20,
    cg_height=0.42,
    track_width=1.65,
    body_length=4.6,
    body_width=2.0,
    mu=1.5,
    b_front=13.0,
    b_rear=15.0,
    c_front=1.6,
    c_rear=1.3,
    e_curv=0.1,
    front_grip=0.95,
    esc_gain=6.0,
    max_steer=0.42,
    torque_peak=520.0,
    redline=7800.0,
    gears=(3.2, 2.35, 1.85, 1.5, 1.25, 1.07),
    final_drive=3.3,
    wheel_radius=0.34,
    driveline_eff=0.9,
    brake_force=2.2 * 1320.0 * GRAVITY,
    brake_bias=0.66,
    cda=0.95,
    cla=2.6,
    aero_balance=0.42,
    rolling=0.015,
    abs_limit=0.85,
    tc_limit=0.95,
)

ROADSTER = VehicleParams(
    name="roadster",
    mass=1130.0,
    yaw_inertia=1500.0,
    lf=1.15,
    lr=1.16,
    cg_height=0.46,
    track_width=1.50,
    body_length=3.95,
    body_width=1.74,
    mu=1.1,
    b_front=11.0,
    b_rear=12.5,
    c_front=1.6,
    c_rear=1.3,
    e_curv=0.1,
    front_grip=0.95,
    esc_gain=6.0,
    max_steer=0.5,
    torque_peak=205.0,
    redline=7500.0,
    gears=(5.09, 2.99, 2.04, 1.58, 1.28, 1.0),
    final_drive=2.87,
    wheel_radius=0.31,
    driveline_eff=0.9,
    brake_force=1.6 * 1130.0 * GRAVITY,
    brake_bias=0.66,
    cda=0.74,
    cla=0.0,
    aero_balance=0.5,
    rolling=0.015,
    abs_limit=0.85,
    tc_limit=0.95,
)


class ParamTable:
    """Parameters of K cars as arrays of shape (K,), gear ratios as (K, G)."""

    def __init__(self, cars: list[VehicleParams]) -> None:
        if not cars:
            raise ValueError("at least one car is needed")
        n_gears = {len(c.gears) for c in cars}
        if len(n_gears) != 1:
            raise ValueError("all cars in one batch need the same number of gears")
        for f in fields(VehicleParams):
            if f.name not in ("name", "gears"):
                setattr(self, f.name, np.array([getattr(c, f.name) for c in cars], float))
        self.gears = np.array([c.gears for c in cars], float)
        self.n_gears = n_gears.pop()
        # Flat gear table: ratio of car i in gear g is gear_flat[gear_base[i] + g].
        self.gear_flat = np.concatenate([[0.0], self.gears.ravel()])
        self.gear_base = np.arange(len(cars)) * self.n_gears
        self.names = [c.name for c in cars]
        self.wheelbase = self.lf + self.lr
        self.drag_k = 0.5 * AIR_DENSITY * self.cda
        self.down_k = 0.5 * AIR_DENSITY * self.cla
        self.rpm_per_ms = self.final_drive / self.wheel_radius * 60.0 / (2.0 * np.pi)
        self.force_k = self.torque_peak * self.final_drive * self.driveline_eff / self.wheel_radius
        self.weight = self.mass * GRAVITY
        # Per-car constants of the substep, computed once.
        self.up_rpm = 0.96 * self.redline
        self.down_rpm = 0.55 * self.redline
        self.idle_rpm = 0.15 * self.redline
        self.inv_redline = 1.0 / self.redline
        self.static_f = self.weight * self.lr / self.wheelbase
        self.static_r = self.weight * self.lf / self.wheelbase
        self.transfer_k = self.mass * self.cg_height / self.wheelbase
        self.down_f = self.down_k * self.aero_balance
        self.down_r = self.down_k * (1.0 - self.aero_balance)
        self.mu_f = self.mu * self.front_grip
        self.abs_cap = np.minimum(self.abs_limit, 1.0)
        self.tc_cap = np.minimum(self.tc_limit, 1.0)
        self.brake_f = self.brake_force * self.brake_bias
        self.brake_r = self.brake_force * (1.0 - self.brake_bias)
        self.roll_force = self.rolling * self.weight
        self.inv_mass = 1.0 / self.mass
        self.inv_inertia = 1.0 / self.yaw_inertia
        #: (K, P) constants of the compiled substep, columns as kernels.PARAM_COLUMNS.
        self.kernel_table = np.ascontiguousarray(
            np.column_stack([getattr(self, c) for c in kernels.PARAM_COLUMNS])
        )
        self.gear_base = self.gear_base.astype(np.int64)


class _Row:
    """One named row of ``VehicleState.data``; assigning to it writes into the row."""

    def __init__(self, index: int) -> None:
        self.index = index

    def __get__(self, st: VehicleState, owner: type | None = None) -> Array:
        return st.data[self.index]

    def __set__(self, st: VehicleState, value: ArrayLike) -> None:
        st.data[self.index][...] = value


class VehicleState:
    """Dynamic state of K cars (SI units, body-frame velocities).

    All values live in one (11, K) array ``data``, rows in the order of ``names``,
    which the compiled substep updates in place; each name reads and writes its row.
    """

    names = ("x", "y", "yaw", "vx", "vy", "r", "gear", "ax", "ay", "fy_front", "rpm")
    x, y, yaw, vx, vy, r, gear, ax, ay, fy_front, rpm = (_Row(i) for i in range(11))

    def __init__(self, k: int) -> None:
        self.data = np.zeros((len(self.names), k))
        self.gear = 1.0

    def copy(self) -> VehicleState:
        """A deep copy (arrays copied)."""
        out = VehicleState.__new__(VehicleState)
        out.data = self.data.copy()
        return out

    def place(self, rows: NDArray[np.int64], x: Array, y: Array, yaw: Array) -> None:
        """Put cars ``rows`` at rest at the given poses (first gear)."""
        for name in self.names:
            getattr(self, name)[rows] = 0.0
        self.x[rows], self.y[rows], self.yaw[rows] = x, y, yaw
        self.gear[rows] = 1.0

    @property
    def speed(self) -> Array:
        """Ground speed (m/s)."""
        return np.hypot(self.vx, self.vy)


def _per_car(value: ArrayLike, k: int) -> Array:
    """``value`` as a float array of shape (k,) (a scalar is repeated)."""
    a = np.asarray(value, dtype=float)
    return a if a.shape == (k,) else np.broadcast_to(a, (k,)).copy()


def engine_torque_fraction(rpm_ratio: Array) -> Array:
    """Share of peak torque at ``rpm / redline`` (zero past the limiter)."""
    return np.interp(rpm_ratio, TORQUE_RPM, TORQUE_FRAC)


def substep(
    st: VehicleState,
    p: ParamTable,
    steer: Array,
    throttle: Array,
    brake: Array,
    dt: float,
    n: int = 1,
) -> None:
    """Advance all cars by ``n`` substeps of ``dt`` seconds in place, inputs held.

    Parameters
    ----------
    st : state, modified in place.
    p : parameters, one row per car.
    steer : normalised steering in [-1, 1] (+1 = full lock left).
    throttle, brake : pedal positions in [0, 1].
    dt : step (s); 1/120 s or less.
    n : number of substeps.

    The model, per substep: the gearbox shifts on rpm with hysteresis (one gear at
    most); vertical loads take the longitudinal transfer of the last substep's
    acceleration and the downforce; brake and drive forces are capped by ABS and
    traction control and by adhesion; the friction ellipse gives the lateral force
    left, shaped by the magic formula of the slip angle; stability control pulls the
    yaw rate back toward what the grip sustains; below the blend speed slip-free
    bicycle kinematics take over. The loop is compiled (``kernels.vehicle_substeps``).
    """
    k = st.data.shape[1]
    kernels.vehicle_substeps(
        st.data,
        p.kernel_table,
        p.gear_flat,
        p.gear_base,
        p.n_gears,
        _per_car(steer, k),
        _per_car(throttle, k),
        _per_car(brake, k),
        float(dt),
        int(n),
        TORQUE_RPM,
        TORQUE_FRAC,
        BLEND_LOW,
        BLEND_HIGH,
    )


def wheel_slip_angles(vx: Array, vy: Array, r: Array, steer: Array, p: ParamTable) -> Array:
    """Slip angles (rad) of the four wheels, columns fl, fr, rl, rr."""
    out = np.empty((np.shape(vx)[0], 4))
    kernels.slip_angles(
        vx, vy, r, steer, p.lf, p.lr, p.track_width, p.max_steer, out
    )  # fmt: skip
    return out


def grip_limits(p: VehicleParams, speed: Array) -> tuple[Array, Array]:
    """Peak lateral acceleration and braking deceleration (m/s^2) at ``speed``."""
    down = 0.5 * AIR_DENSITY * p.cla * speed**2
    a = p.mu * (GRAVITY + down / p.mass)
    return a, a * min(p.abs_limit, 1.0) + 0.5 * AIR_DENSITY * p.cda * speed**2 / p.mass


def drive_acceleration(p: VehicleParams, speed: Array) -> Array:
    """Longitudinal acceleration (m/s^2) at full throttle in the best gear, minus resistance."""
    speed = np.asarray(speed, float)
    ratios = np.array(p.gears)
    rpm = speed[:, None] * p.final_drive / p.wheel_radius * 60 / (2 * np.pi) * ratios[None, :]
    rpm_c = np.maximum(rpm, 0.15 * p.redline)
    frac = engine_torque_fraction(rpm_c / p.redline)
    frac = np.where(rpm > 0.985 * p.redline, 0.0, frac)
    force = (frac * ratios).max(axis=1) * p.torque_peak * p.final_drive * p.driveline_eff
    force = force / p.wheel_radius
    rear = p.mu * (p.mass * GRAVITY * p.lf / p.wheelbase) * min(p.tc_limit, 1.0)
    resist = 0.5 * AIR_DENSITY * p.cda * speed**2 + p.rolling * p.mass * GRAVITY
    return (np.minimum(force, rear) - resist) / p.mass

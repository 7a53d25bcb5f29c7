"""Compiled inner loops of the simulator (numba): physics, geometry, the line follower.

Each kernel loops over cars in machine code and writes into arrays it is given, so one
call costs about a microsecond however few cars there are: the single-car step of the
live loop and the 1,024-car step of training use the same code. Only the simulator's own
functions call them (``vehicle.substep`` and ``wheel_slip_angles``, ``Track.sample``,
``project`` and ``cast_rays``, ``follower.follow_rows``, ``opponent.opponent_inputs`` and
the core's box gaps and wheels off track). Compiled code is cached next to this file.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Columns of ``ParamTable.kernel_table``: per-car constants the substep reads.
PARAM_COLUMNS = (
    "max_steer",
    "rpm_per_ms",
    "up_rpm",
    "down_rpm",
    "idle_rpm",
    "inv_redline",
    "force_k",
    "transfer_k",
    "static_f",
    "static_r",
    "down_f",
    "down_r",
    "mu_f",
    "mu",
    "brake_f",
    "brake_r",
    "abs_cap",
    "tc_cap",
    "lf",
    "lr",
    "b_front",
    "c_front",
    "b_rear",
    "c_rear",
    "e_curv",
    "drag_k",
    "roll_force",
    "inv_mass",
    "inv_inertia",
    "mass",
    "esc_gain",
    "wheelbase",
)
(
    _MAX_STEER,
    _RPM_PER_MS,
    _UP_RPM,
    _DOWN_RPM,
    _IDLE_RPM,
    _INV_REDLINE,
    _FORCE_K,
    _TRANSFER_K,
    _STATIC_F,
    _STATIC_R,
    _DOWN_F,
    _DOWN_R,
    _MU_F,
    _MU,
    _BRAKE_F,
    _BRAKE_R,
    _ABS_CAP,
    _TC_CAP,
    _LF,
    _LR,
    _B_FRONT,
    _C_FRONT,
    _B_REAR,
    _C_REAR,
    _E_CURV,
    _DRAG_K,
    _ROLL_FORCE,
    _INV_MASS,
    _INV_INERTIA,
    _MASS,
    _ESC_GAIN,
    _WHEELBASE,
) = range(len(PARAM_COLUMNS))

# --- constants of the physics substep (read at compile time) --------------------------------
#: Least vertical load on an axle (N), so that grip never vanishes over a crest.
MIN_AXLE_LOAD_N = 50.0
#: Brake force ramps in with speed at this rate (1/(m/s)): full from 0.5 m/s, none at rest.
BRAKE_RAMP_PER_MPS = 2.0
#: Speed floor (m/s) in slip angles and body slip, so they stay finite at rest.
SLIP_MIN_SPEED_MPS = 1.0
#: Rolling resistance ramps in linearly up to this speed (m/s), so a car at rest stays put.
ROLL_FULL_SPEED_MPS = 1.0
#: Stability control lets the yaw rate exceed what the grip sustains by this factor.
ESC_YAW_MARGIN = 1.1
#: Body slip angle (rad) beyond which stability control counter-steers a slide.
ESC_SLIDE_RAD = 0.05
#: ... with this gain, relative to the yaw-rate gain ``esc_gain``.
ESC_SLIDE_GAIN = 4.0
#: Stability control fades in between these speeds (m/s): start, and span to full effect.
ESC_FADE_START_MPS = 3.0
ESC_FADE_SPAN_MPS = 5.0
#: Shortest step of a ray (m): sphere tracing advances at least this far per read.
RAY_MIN_STEP_M = 0.3
#: Wheels per car, for the share of wheels off the track.
N_WHEELS = 4.0

# --- constants of the line follower and the opponents' aims ------------------------------
#: The heading error is read this far ahead in time (s).
FOLLOW_HEADING_LOOKAHEAD_S = 0.1
#: Softens the lateral correction at low speed (m/s added to the speed under the arctangent).
FOLLOW_LATERAL_SOFT_MPS = 5.0
#: The target speed is read this far ahead (m) beyond the preview distance.
FOLLOW_SPEED_LOOKAHEAD_M = 2.0
#: Throttle is released when the car is faster than its target by more than this (m/s).
FOLLOW_COAST_BAND_MPS = 0.3
#: Least share of the throttle left at full steering lock.
FOLLOW_MIN_THROTTLE_AT_LOCK = 0.15
#: The lift for a lateral error reaches its full gain at this speed (m/s).
FOLLOW_LIFT_FULL_SPEED_MPS = 20.0
#: An ego car within this lateral distance (m) of an opponent is in its lane.
OPPONENT_LANE_HALF_WIDTH_M = 2.6
#: Time gap (s) an opponent keeps behind a slower ego, beyond its follow gap; also the
#: speed lost per metre of overshoot when already too close (1/s).
OPPONENT_TIME_GAP_S = 0.5


@njit(cache=True)
def _clip01(v: float) -> float:
    return min(max(v, 0.0), 1.0)


@njit(cache=True)
def _sign(v: float) -> float:
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@njit(cache=True)
def _interp(x: float, xp: np.ndarray, fp: np.ndarray) -> float:
    """np.interp for one value: linear between knots, the end values outside."""
    if x <= xp[0]:
        return fp[0]
    last = xp.shape[0] - 1
    if x >= xp[last]:
        return fp[last]
    j = 1
    while xp[j] < x:
        j += 1
    f = (x - xp[j - 1]) / (xp[j] - xp[j - 1])
    return fp[j - 1] + f * (fp[j] - fp[j - 1])


@njit(cache=True)
def _pacejka(alpha: float, b: float, c: float, e: float) -> float:
    ba = b * alpha
    return math.sin(c * math.atan(ba - e * (ba - math.atan(ba))))


@njit(cache=True)
def vehicle_substeps(
    state: np.ndarray,
    p: np.ndarray,
    gear_flat: np.ndarray,
    gear_base: np.ndarray,
    n_gears: int,
    steer: np.ndarray,
    throttle: np.ndarray,
    brake: np.ndarray,
    dt: float,
    n_sub: int,
    torque_rpm: np.ndarray,
    torque_frac: np.ndarray,
    blend_low: float,
    blend_high: float,
) -> None:
    """Advance every car ``n_sub`` substeps of ``dt`` in place (see ``vehicle.substep``).

    ``state`` is (11, K) in the order of ``VehicleState.names``; ``p`` is (K, P) in the
    order of ``PARAM_COLUMNS``.
    """
    x, y, yaw, vx_a, vy_a, r_a = state[0], state[1], state[2], state[3], state[4], state[5]
    gear_a, ax_a, ay_a, fyf_a, rpm_a = state[6], state[7], state[8], state[9], state[10]
    blend = blend_high - blend_low
    for k in range(state.shape[1]):
        q = p[k]
        delta = steer[k] * q[_MAX_STEER]
        cd, sd = math.cos(delta), math.sin(delta)
        for _ in range(n_sub):
            vx, vy, r = vx_a[k], vy_a[k], r_a[k]
            gear = gear_a[k]
            # Gearbox: shift on rpm with hysteresis, one gear per substep at most.
            ratio = gear_flat[gear_base[k] + int(gear)]
            rpm = vx * q[_RPM_PER_MS] * ratio
            if rpm > q[_UP_RPM] and gear < n_gears:
                gear += 1.0
            elif rpm < q[_DOWN_RPM] and gear > 1.0:
                gear -= 1.0
            gear_a[k] = gear
            ratio = gear_flat[gear_base[k] + int(gear)]
            rpm = max(vx * q[_RPM_PER_MS] * ratio, q[_IDLE_RPM])
            rpm_a[k] = rpm
            frac = _interp(rpm * q[_INV_REDLINE], torque_rpm, torque_frac)
            drive = throttle[k] * frac * q[_FORCE_K] * ratio
            # Vertical loads with longitudinal transfer (from last substep's acceleration).
            v2 = vx * vx
            transfer = q[_TRANSFER_K] * ax_a[k]
            fz_f = max(q[_STATIC_F] - transfer + q[_DOWN_F] * v2, MIN_AXLE_LOAD_N)
            fz_r = max(q[_STATIC_R] + transfer + q[_DOWN_R] * v2, MIN_AXLE_LOAD_N)
            cap_f, cap_r = q[_MU_F] * fz_f, q[_MU] * fz_r
            # Longitudinal forces, limited by ABS / traction control and by adhesion.
            moving = min(vx * BRAKE_RAMP_PER_MPS, 1.0) * brake[k]
            fx_f = -min(moving * q[_BRAKE_F], q[_ABS_CAP] * cap_f)
            fx_r = min(drive, q[_TC_CAP] * cap_r) - min(moving * q[_BRAKE_R], q[_ABS_CAP] * cap_r)
            # Friction ellipse: what longitudinal force uses is lost laterally.
            uf, ur = fx_f / cap_f, fx_r / cap_r
            lat_f = cap_f * math.sqrt(max(1.0 - uf * uf, 0.0))
            lat_r = cap_r * math.sqrt(max(1.0 - ur * ur, 0.0))
            vxs = max(vx, SLIP_MIN_SPEED_MPS)
            alpha_f = delta - math.atan2(vy + q[_LF] * r, vxs)
            alpha_r = -math.atan2(vy - q[_LR] * r, vxs)
            w0 = _clip01((vx - blend_low) / blend)
            fy_f = lat_f * _pacejka(alpha_f, q[_B_FRONT], q[_C_FRONT], q[_E_CURV]) * w0
            fy_r = lat_r * _pacejka(alpha_r, q[_B_REAR], q[_C_REAR], q[_E_CURV]) * w0
            resist = q[_DRAG_K] * v2 + q[_ROLL_FORCE] * min(vx, ROLL_FULL_SPEED_MPS)
            front_lat = fy_f * cd + fx_f * sd
            ax = (fx_r + fx_f * cd - fy_f * sd - resist) * q[_INV_MASS]
            ay_body = (fy_r + front_lat) * q[_INV_MASS]
            r_dot = (q[_LF] * front_lat - q[_LR] * fy_r) * q[_INV_INERTIA]
            # Stability control: pull the yaw rate back toward what the grip can sustain.
            r_max = ESC_YAW_MARGIN * (cap_f + cap_r) / (q[_MASS] * vxs)
            excess = max(abs(r) - r_max, 0.0) * _sign(r)
            beta = vy / vxs
            slide = max(abs(beta) - ESC_SLIDE_RAD, 0.0) * _sign(beta)
            esc_fade = min(max((vx - ESC_FADE_START_MPS) / ESC_FADE_SPAN_MPS, 0.0), 1.0)
            r_dot = r_dot - q[_ESC_GAIN] * excess + ESC_SLIDE_GAIN * q[_ESC_GAIN] * slide * esc_fade
            vx_new = max(vx + (ax + vy * r) * dt, 0.0)
            vy_dyn = vy + (ay_body - vx * r) * dt
            r_dyn = r + r_dot * dt
            # Kinematic blend at low speed: slip-free bicycle kinematics.
            w = _clip01((vx_new - blend_low) / blend)
            r_kin = vx_new * (sd / cd) / q[_WHEELBASE]
            vy_new = w * vy_dyn + (1.0 - w) * r_kin * q[_LR]
            r_new = w * r_dyn + (1.0 - w) * r_kin
            cy, sy = math.cos(yaw[k]), math.sin(yaw[k])
            x[k] += (vx_new * cy - vy_new * sy) * dt
            y[k] += (vx_new * sy + vy_new * cy) * dt
            yaw[k] += r_new * dt
            vx_a[k], vy_a[k], r_a[k] = vx_new, vy_new, r_new
            ax_a[k], ay_a[k] = ax, ay_body
            fyf_a[k] = fy_f / cap_f


@njit(cache=True)
def march_rays(
    grid: np.ndarray,
    x0: float,
    y0: float,
    cell: float,
    x: np.ndarray,
    y: np.ndarray,
    angles: np.ndarray,
    max_range: float,
    iterations: int,
    out: np.ndarray,
) -> None:
    """Sphere-trace rays (N, R) through a signed-distance grid; distances into ``out``.

    A step advances by the distance read at the current cell (at least ``RAY_MIN_STEP_M``) while the
    cell is on the track, and stops at ``max_range``; cells outside the grid read the
    nearest edge cell.
    """
    ny, nx = grid.shape
    n_rays = angles.shape[1]
    ca = np.empty(n_rays)
    sa = np.empty(n_rays)
    d = np.empty(n_rays)
    for i in range(angles.shape[0]):
        ox = (x[i] - x0) / cell + 0.5
        oy = (y[i] - y0) / cell + 0.5
        for j in range(n_rays):
            ca[j] = math.cos(angles[i, j]) / cell
            sa[j] = math.sin(angles[i, j]) / cell
            d[j] = 0.0
        # Rays of one car advance together: their independent grid reads overlap.
        for _ in range(iterations):
            moving = False
            for j in range(n_rays):
                if d[j] >= max_range:
                    continue
                cx = min(max(int(ox + ca[j] * d[j]), 0), nx - 1)
                cy = min(max(int(oy + sa[j] * d[j]), 0), ny - 1)
                f = grid[cy, cx]
                if f > 0.0:
                    d[j] = min(d[j] + max(f, RAY_MIN_STEP_M), max_range)
                    moving = True
            if not moving:
                break
        for j in range(n_rays):
            out[i, j] = d[j]


@njit(cache=True)
def _sample(table: np.ndarray, s: float, inv_ds: float) -> float:
    """Linear interpolation of a closed per-point table at arc length ``s`` (any lap)."""
    n = table.shape[0]
    u = s * inv_ds
    i0 = math.floor(u)
    f = u - i0
    i = int(i0) % n
    lo = table[i]
    hi = table[i + 1] if i + 1 < n else table[0]
    return lo + f * (hi - lo)


@njit(cache=True)
def sample_closed(table: np.ndarray, s: np.ndarray, inv_ds: float, out: np.ndarray) -> None:
    """``_sample`` at every arc length of ``s`` (any shape, C-contiguous) into ``out``."""
    flat_s = s.ravel()
    flat_out = out.ravel()
    for k in range(flat_s.shape[0]):
        flat_out[k] = _sample(table, flat_s[k], inv_ds)


#: Order of the gains vector of ``follow_line`` (fields of follower.FollowerGains).
GAIN_NAMES = (
    "feedforward_time",
    "heading_gain",
    "lateral_gain",
    "drift_lift",
    "speed_preview",
    "throttle_gain",
    "throttle_hold",
    "brake_gain",
    "brake_deadband",
    "yaw_damping",
    "lock_throttle",
)


@njit(cache=True)
def follow_line(
    curvature: np.ndarray,
    heading: np.ndarray,
    offset: np.ndarray,
    speed_table: np.ndarray,
    wl: np.ndarray,
    wr: np.ndarray,
    ds: float,
    length: float,
    edge_margin: float,
    gains: np.ndarray,
    cars: np.ndarray,
    aims: np.ndarray,
    out: np.ndarray,
) -> None:
    """Line-following inputs (N, 3) into ``out``; see ``follower.follow`` for the law.

    ``cars`` is (7, N): s, speed, yaw, n, yaw rate, wheelbase, max steer (rows in this
    order); ``aims`` is (4, N): offset shift, speed scale, speed cap
    and late-braking distance.
    """
    inv_ds = 1.0 / ds
    npts = heading.shape[0]
    g_ff, g_head, g_lat, g_lift, g_prev = gains[0], gains[1], gains[2], gains[3], gains[4]
    g_thr, g_hold, g_brk, g_dead, g_yaw, g_lock = (
        gains[5],
        gains[6],
        gains[7],
        gains[8],
        gains[9],
        gains[10],
    )
    for k in range(cars.shape[1]):
        s, v, yaw, n = cars[0, k], cars[1, k], cars[2, k], cars[3, k]
        kappa = _sample(curvature, s + g_ff * v, inv_ds)
        i = int(((s + FOLLOW_HEADING_LOOKAHEAD_S * v) % length) / ds) % npts
        heading_err = (heading[i] - yaw + math.pi) % (2.0 * math.pi) - math.pi
        # The shifted line is kept inside the edges (less the line's own margin).
        left, right = _sample(wl, s, inv_ds), _sample(wr, s, inv_ds)
        aim = _sample(offset, s, inv_ds) + aims[0, k]
        aim = min(max(aim, -right + edge_margin), left - edge_margin)
        lateral_err = aim - n
        delta = (
            math.atan(cars[5, k] * kappa)
            + g_head * heading_err
            + math.atan(g_lat * lateral_err / (v + FOLLOW_LATERAL_SOFT_MPS))
        )
        steer = delta / cars[6, k] - g_yaw * (cars[4, k] - v * kappa)
        ahead = s + g_prev * v + FOLLOW_SPEED_LOOKAHEAD_M - aims[3, k]
        v_target = _sample(speed_table, ahead, inv_ds) * aims[1, k]
        err = min(v_target, aims[2, k]) - v
        throttle = 0.0 if err < -FOLLOW_COAST_BAND_MPS else min(max(g_hold + g_thr * err, 0.0), 1.0)
        throttle *= min(max(g_lock - abs(steer), FOLLOW_MIN_THROTTLE_AT_LOCK), 1.0)
        lift = g_lift * abs(lateral_err) * min(v / FOLLOW_LIFT_FULL_SPEED_MPS, 1.0)
        throttle *= min(max(1.0 - lift, 0.0), 1.0)
        brake = min(max(g_brk * (-err - g_dead), 0.0), 1.0)
        out[k, 0] = min(max(steer, -1.0), 1.0)
        out[k, 1] = 2.0 * throttle - 1.0
        out[k, 2] = 2.0 * brake - 1.0


@njit(cache=True)
def project_local(
    ax: np.ndarray,
    ay: np.ndarray,
    dx: np.ndarray,
    dy: np.ndarray,
    len2: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    guess: np.ndarray,
    lo: int,
    hi: int,
    index: np.ndarray,
    t_out: np.ndarray,
    n_out: np.ndarray,
) -> None:
    """Nearest segment i -> i+1 of the centre line in ``guess + [lo, hi]`` for each point.

    Writes the segment index, the position t in [0, 1] along it and the signed
    perpendicular offset (+ = left). Ties go to the first segment in the window.
    """
    npts = ax.shape[0]
    for k in range(x.shape[0]):
        best = np.inf
        bi, bt, bn = 0, 0.0, 0.0
        for off in range(lo, hi + 1):
            i = (guess[k] + off) % npts
            rx, ry = x[k] - ax[i], y[k] - ay[i]
            t = min(max((rx * dx[i] + ry * dy[i]) / len2[i], 0.0), 1.0)
            ex, ey = rx - t * dx[i], ry - t * dy[i]
            e2 = ex * ex + ey * ey
            if e2 < best:
                best = e2
                bi, bt = i, t
                bn = (dx[i] * ry - dy[i] * rx) / math.sqrt(len2[i])
        index[k], t_out[k], n_out[k] = bi, bt, bn


@njit(cache=True)
def opponent_relations(
    state: np.ndarray,
    half: np.ndarray,
    n: int,
    m: int,
    gap: np.ndarray,
    near_dist: np.ndarray,
    near_row: np.ndarray,
) -> None:
    """Each ego's box gap to its nearest opponent box, and its nearest opponent by centre.

    Cars 0..n-1 of ``state`` (11, K) are egos; ego i's opponents are rows
    n + i*m .. n + i*m + m-1. ``half`` (K, 2) holds half lengths and widths. The gap is
    the separating-axis measure: the largest separation along the four box axes, exact
    for parallel boxes, a lower bound otherwise, minus the penetration when they overlap.
    """
    x, y, yaw = state[0], state[1], state[2]
    for i in range(n):
        ce, se = math.cos(yaw[i]), math.sin(yaw[i])
        el, ew = half[i, 0], half[i, 1]
        best_gap, best_d, best_row = np.inf, np.inf, -1
        for j in range(n + i * m, n + (i + 1) * m):
            dx, dy = x[j] - x[i], y[j] - y[i]
            d = math.hypot(dx, dy)
            if d < best_d:
                best_d, best_row = d, j
            co, so = math.cos(yaw[j]), math.sin(yaw[j])
            c = abs(ce * co + se * so)
            s = abs(se * co - ce * so)
            ol, ow = half[j, 0], half[j, 1]
            g0 = abs(dx * ce + dy * se) - el - ol * c - ow * s
            g1 = abs(dy * ce - dx * se) - ew - ol * s - ow * c
            g2 = abs(dx * co + dy * so) - ol - el * c - ew * s
            g3 = abs(dy * co - dx * so) - ow - el * s - ew * c
            best_gap = min(best_gap, max(max(g0, g1), max(g2, g3)))
        gap[i], near_dist[i], near_row[i] = best_gap, best_d, best_row


@njit(cache=True)
def wheels_out(
    state: np.ndarray,
    lat: np.ndarray,
    s: np.ndarray,
    idx: np.ndarray,
    heading: np.ndarray,
    wl: np.ndarray,
    wr: np.ndarray,
    inv_ds: float,
    lf: np.ndarray,
    lr: np.ndarray,
    track_width: np.ndarray,
    out: np.ndarray,
) -> None:
    """Share of each car's four wheels beyond a track edge (wheels from Frenet offsets)."""
    yaw = state[2]
    for i in range(out.shape[0]):
        err = yaw[i] - heading[idx[i]]
        c, sn = math.cos(err), math.sin(err)
        left, right = _sample(wl, s[i], inv_ds), _sample(wr, s[i], inv_ds)
        half = 0.5 * track_width[i]
        count = 0
        for lon, side in ((lf[i], half), (lf[i], -half), (-lr[i], half), (-lr[i], -half)):
            wheel_n = lat[i] + lon * sn + side * c
            if wheel_n > left or wheel_n < -right:
                count += 1
        out[i] = count / N_WHEELS


@njit(cache=True)
def opponent_aims(
    cars: np.ndarray,
    ego: np.ndarray,
    offset: np.ndarray,
    wl: np.ndarray,
    wr: np.ndarray,
    inv_ds: float,
    edge_margin: float,
    style: np.ndarray,
    aims: np.ndarray,
) -> None:
    """What each opponent aims for (``follow_line``'s aims) given its ego car.

    ``style``: aggression, defend range, follow range, follow deceleration, follow gap,
    speed scale (``opponent._style_vector``).
    """
    aggression, defend, reach, decel, keep, scale = (
        style[0],
        style[1],
        style[2],
        style[3],
        style[4],
        style[5],
    )
    for k in range(cars.shape[1]):
        s, speed, n = cars[0, k], cars[1, k], cars[3, k]
        ego_ds, ego_n, ego_v = ego[0, k], ego[1, k], ego[2, k]
        shift = 0.0
        if -defend < ego_ds < 0.0:  # the ego car is close behind: defend the line
            left, right = _sample(wl, s, inv_ds), _sample(wr, s, inv_ds)
            block = min(max(ego_n, -right + edge_margin), left - edge_margin)
            shift = aggression * (block - _sample(offset, s, inv_ds))
        cap = np.inf
        if 0.0 < ego_ds < reach and abs(ego_n - n) < OPPONENT_LANE_HALF_WIDTH_M:
            # Brake in time for a slower (or stopped) ego car in the lane ahead.
            room = ego_ds - keep - OPPONENT_TIME_GAP_S * speed
            if room > 0.0:
                cap = math.sqrt(ego_v * ego_v + 2.0 * decel * room)
            else:
                cap = max(ego_v + OPPONENT_TIME_GAP_S * room, 0.0)
        aims[0, k], aims[1, k], aims[2, k], aims[3, k] = shift, scale, cap, 0.0


@njit(cache=True)
def slip_angles(
    vx: np.ndarray,
    vy: np.ndarray,
    r: np.ndarray,
    steer: np.ndarray,
    lf: np.ndarray,
    lr: np.ndarray,
    track_width: np.ndarray,
    max_steer: np.ndarray,
    out: np.ndarray,
) -> None:
    """Slip angles (rad) of the four wheels into ``out`` (N, 4), columns fl, fr, rl, rr."""
    for i in range(out.shape[0]):
        delta = steer[i] * max_steer[i]
        vxs = max(vx[i], SLIP_MIN_SPEED_MPS)
        half = 0.5 * track_width[i] * r[i]
        front_vy = vy[i] + lf[i] * r[i]
        rear_vy = vy[i] - lr[i] * r[i]
        out[i, 0] = delta - math.atan2(front_vy, vxs - half)
        out[i, 1] = delta - math.atan2(front_vy, vxs + half)
        out[i, 2] = -math.atan2(rear_vy, vxs - half)
        out[i, 3] = -math.atan2(rear_vy, vxs + half)


@njit(cache=True)
def passing_offsets(
    s: np.ndarray,
    n: np.ndarray,
    speed: np.ndarray,
    opp_ds: np.ndarray,
    opp_n: np.ndarray,
    opp_speed: np.ndarray,
    curvature: np.ndarray,
    offset: np.ndarray,
    wl: np.ndarray,
    wr: np.ndarray,
    inv_ds: float,
    lookahead: np.ndarray,
    margin: float,
    engage: float,
    pass_offset: float,
    follow_gap: float,
    shift_out: np.ndarray,
    cap_out: np.ndarray,
) -> None:
    """The overtaking driver's lateral shift and speed cap per car (``drivers.OvertakingDriver``).

    The same operations, in the same order, as the numpy expressions it replaced (the values
    are the same to the bit): pass beside the opponent on the side with more room where the
    road ahead is straight (or alongside, to finish a pass), else follow at a gap.
    """
    for k in range(s.shape[0]):
        ds, on = opp_ds[k], opp_n[k]
        near = ds > -12.0 and ds < engage
        bend = 0.0
        for j in range(lookahead.shape[0]):
            bend = max(bend, abs(_sample(curvature, s[k] + lookahead[j], inv_ds)))
        straight = bend < 1.0 / 250.0
        alongside = ds < 8.0 and ds > -12.0
        apart = abs(n[k] - on)
        committed = alongside and apart > 2.6
        left = on + pass_offset
        right = on - pass_offset
        room_left = _sample(wl, s[k], inv_ds) - margin - left
        room_right = right - (-_sample(wr, s[k], inv_ds) + margin)
        side = n[k] - on
        go_left = side > 0.0 if abs(side) > 1.0 else room_left >= room_right
        fits = (room_left if go_left else room_right) >= 0.0 and (straight or committed)
        own = _sample(offset, s[k], inv_ds)
        shift_out[k] = ((left if go_left else right) - own) if (near and fits) else 0.0
        behind = ds > 0.0 and ds < 150.0 and apart < 2.6
        room = ds - follow_gap - 0.8 * speed[k]
        cap = np.inf
        if behind:  # follow_speed(opp_speed, room, 5.0)
            lead = opp_speed[k]
            if room > 0.0:
                cap = math.sqrt(lead * lead + 2.0 * 5.0 * room)
            else:
                cap = max(lead + 0.5 * room, 0.0)
        cap_out[k] = cap

"""Racing line and speed profile on a track, for one car's grip and power.

The line is the track's reference path when the file has one, otherwise a
minimum-curvature line found by smoothing inside the track edges. The speed
profile comes from the line's curvature, the car's grip (with downforce) and a
forward (power) / backward (braking) pass; where it falls the driver brakes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d
from scipy.sparse.linalg import spsolve

from hcsf.sim.track import Array, Track
from hcsf.sim.vehicle import VehicleParams, drive_acceleration, grip_limits

#: Phase labels of the accelerate/brake segments (the paper's green/red arrowheads).
ACCELERATE, BRAKE, HOLD = 1, -1, 0


@dataclass
class RacingLine:
    """A racing line on a track's Frenet grid, with a speed profile.

    Attributes
    ----------
    offset : lateral offset n of the line at each track table point (m).
    x, y : world positions of the line (m).
    heading : tangent direction of the line (rad).
    curvature : curvature of the line (1/m).
    speed : target speed at each point (m/s).
    phase : ACCELERATE, BRAKE or HOLD at each point.
    lap_time : time of one lap at ``speed`` (s).
    """

    track: Track
    offset: Array
    x: Array
    y: Array
    heading: Array
    curvature: Array
    speed: Array
    phase: Array
    lap_time: float
    edge_margin: float

    def segments(self) -> list[tuple[float, float, str]]:
        """Contiguous (s_start, s_end, "accelerate" | "brake" | "hold") stretches."""
        labels = {ACCELERATE: "accelerate", BRAKE: "brake", HOLD: "hold"}
        change = np.flatnonzero(np.diff(self.phase) != 0) + 1
        starts = np.concatenate([[0], change])
        ends = np.concatenate([change, [self.phase.size]])
        s = self.track.s
        out = []
        for a, b in zip(starts, ends, strict=True):
            end = s[b] if b < s.size else self.track.length
            out.append((float(s[a]), float(end), labels[int(self.phase[a])]))
        return out

    def offset_at(self, s: Array) -> Array:
        """Line offset (m) at arc length ``s``."""
        return self.track.sample(self.offset, s)

    def speed_at(self, s: Array) -> Array:
        """Target speed (m/s) at arc length ``s``."""
        return self.track.sample(self.speed, s)

    def closest_point(self, x: Array, y: Array) -> tuple[Array, Array, Array, Array]:
        """Closest points of the line to world points: (s, x, y, heading) per point.

        This is where the paper's rig resets a car after a failure.
        """
        p = self.track.project(np.atleast_1d(x), np.atleast_1d(y))
        n = self.offset_at(p.s)
        px, py = self.track.to_xy(p.s, n)
        return p.s, px, py, self.heading[self.track.index_of(p.s)]


def line_offsets_from_points(track: Track, points: Array) -> Array:
    """Lateral offset on the track grid of a reference polyline given as points."""
    p = track.project(points[:, 0], points[:, 1])
    order = np.argsort(p.s)
    s, n = p.s[order], p.n[order]
    s_ext = np.concatenate([s - track.length, s, s + track.length])
    n_ext = np.concatenate([n, n, n])
    return np.interp(track.s, s_ext, n_ext)


def min_curvature_offsets(track: Track, margin: float, spacing: float = 5.0) -> Array:
    """The minimum-curvature line inside the edges (less ``margin``).

    Minimises the summed squared second difference of the line's points over
    lateral offsets, as a bounded linear least-squares problem.
    """
    m = max(round(track.length / spacing), 10)
    idx = np.round(np.linspace(0, track.n_points, m, endpoint=False)).astype(np.int64)
    px, py = track.cx[idx], track.cy[idx]
    nx, ny = -np.sin(track.heading[idx]), np.cos(track.heading[idx])
    lo = -track.wr[idx] + margin
    hi = track.wl[idx] - margin
    rows = np.repeat(np.arange(m), 3)
    cols = (np.arange(m)[:, None] + np.array([-1, 0, 1])[None, :]).ravel() % m
    vals = np.tile([1.0, -2.0, 1.0], m)
    d2 = sparse.csr_matrix((vals, (rows, cols)), shape=(m, m))
    a = sparse.vstack([d2 @ sparse.diags(nx), d2 @ sparse.diags(ny)]).tocsr()
    b = -np.concatenate([d2 @ px, d2 @ py])
    n = _bounded_least_squares(a, b, lo, np.maximum(hi, lo))
    s_ext = np.concatenate([track.s[idx] - track.length, track.s[idx], track.s[idx] + track.length])
    full = CubicSpline(
        np.append(track.s[idx], track.length), np.append(n, n[0]), bc_type="periodic"
    )(track.s)
    del s_ext
    return np.minimum(np.maximum(full, -track.wr + margin), track.wl - margin)


def _bounded_least_squares(a, b: Array, lo: Array, hi: Array, rounds: int = 40) -> Array:
    """min |a n - b|^2 with lo <= n <= hi, by a primal active-set iteration."""
    h = (a.T @ a + sparse.identity(a.shape[1]) * 1e-6).tocsr()
    g = a.T @ b
    n = np.clip(spsolve(h.tocsc(), g), lo, hi)
    fixed = (n <= lo) | (n >= hi)
    for _ in range(rounds):
        free = ~fixed
        rhs = g[free] - h[free][:, fixed] @ n[fixed]
        n[free] = spsolve(h[free][:, free].tocsc(), rhs)
        out = free & ((n < lo - 1e-9) | (n > hi + 1e-9))
        n = np.clip(n, lo, hi)
        grad = h @ n - g
        release = fixed & (((n <= lo) & (grad < 0)) | ((n >= hi) & (grad > 0)))
        if not out.any() and not release.any():
            break
        fixed = (fixed | out) & ~release
    return n


def speed_profile(
    ds: Array, curvature: Array, car: VehicleParams, grip: float = 1.0
) -> tuple[Array, Array]:
    """Closed-lap speed profile (m/s) and phase, from curvature and the car's limits.

    ``ds`` holds the distance from each point to the next; ``grip`` scales the tyre limit.
    """
    res = 4.0  # table rows per m/s
    speeds = np.arange(0.0, 100.0 + 1.0 / res, 1.0 / res)
    lat_tab, brk_tab = grip_limits(car, speeds)
    lat_tab, brk_tab = lat_tab * grip, brk_tab * grip
    drv_tab = np.maximum(drive_acceleration(car, speeds), 0.0)
    k = np.abs(curvature)
    feasible = speeds[None, :] ** 2 * k[:, None] <= lat_tab[None, :]
    v = speeds[np.maximum(feasible.sum(axis=1) - 1, 0)].tolist()
    lat, brk, drv = lat_tab.tolist(), brk_tab.tolist(), drv_tab.tolist()
    kk, dd = k.tolist(), ds.tolist()
    n, top = len(v), len(lat) - 1
    for _ in range(2):  # two laps so the closed loop settles
        for i in range(n):
            j = (i + 1) % n
            vi = v[i]
            row = min(int(vi * res), top)
            room = max(1.0 - (vi * vi * kk[i] / lat[row]) ** 2, 0.0) ** 0.5
            acc = min(drv[row], lat[row] * room)
            v[j] = min(v[j], (vi * vi + 2.0 * acc * dd[i]) ** 0.5)
        for i in range(n - 1, -1, -1):
            j = (i + 1) % n
            vj = v[j]
            row = min(int(vj * res), top)
            room = max(1.0 - (vj * vj * kk[j] / lat[row]) ** 2, 0.0) ** 0.5
            v[i] = min(v[i], (vj * vj + 2.0 * brk[row] * room * dd[i]) ** 0.5)
    out = np.asarray(v)
    dv = np.roll(out, -1) - out
    phase = np.where(dv > 1e-3, ACCELERATE, np.where(dv < -1e-3, BRAKE, HOLD))
    return out, phase


def compute_racing_line(
    track: Track, car: VehicleParams, grip: float = 0.95, edge_margin: float | None = None
) -> RacingLine:
    """The racing line and speed profile of ``car`` on ``track``.

    Parameters
    ----------
    track : the circuit; its ``reference_xy`` is used as the line when present.
    car : the car whose grip and power shape the speed profile.
    grip : share of the tyre limit the profile uses (below 1 leaves a reserve).
    edge_margin : closest approach of the line's centre to an edge (m).
    """
    margin = car.body_width * 0.5 + 0.2 if edge_margin is None else edge_margin
    if track.reference_xy is not None:
        offset = line_offsets_from_points(track, np.asarray(track.reference_xy, float))
        # Keep the car's body on track: clip to the margin, then round off the kinks.
        for _ in range(3):
            offset = np.minimum(np.maximum(offset, -track.wr + margin), track.wl - margin)
            offset = gaussian_filter1d(offset, sigma=8.0 / track.ds, mode="wrap")
        offset = np.minimum(np.maximum(offset, -track.wr + margin), track.wl - margin)
    else:
        offset = min_curvature_offsets(track, margin)
    x, y = track.to_xy(track.s, offset)
    dx = np.roll(x, -1) - x
    dy = np.roll(y, -1) - y
    ds = np.maximum(np.hypot(dx, dy), 1e-3)
    heading = np.unwrap(np.arctan2(dy, dx))
    dh = np.diff(np.append(heading, heading[0]))
    dh = (dh + np.pi) % (2 * np.pi) - np.pi
    curvature = gaussian_filter1d(dh / ds, sigma=3.0 / track.ds, mode="wrap")
    step = max(round(2.0 / track.ds), 1)
    sub = slice(None, None, step)
    v_sub, _ = speed_profile(
        np.add.reduceat(ds, np.arange(0, ds.size, step)), curvature[sub], car, grip
    )
    grid = track.s[sub]
    ext = np.concatenate([grid - track.length, grid, grid + track.length])
    speed = np.interp(track.s, ext, np.concatenate([v_sub, v_sub, v_sub]))
    dv = np.roll(speed, -1) - speed
    phase = np.where(dv > 1e-4, ACCELERATE, np.where(dv < -1e-4, BRAKE, HOLD))
    lap_time = float(np.sum(ds / np.maximum(0.5 * (speed + np.roll(speed, -1)), 0.5)))
    return RacingLine(
        track=track,
        offset=offset,
        x=x,
        y=y,
        heading=heading,
        curvature=curvature,
        speed=speed,
        phase=phase,
        lap_time=lap_time,
        edge_margin=margin,
    )

"""A closed race track: centre line, widths, Frenet projection and edge distances.

Every geometric table is precomputed once on a uniform arc-length grid so that
per-step queries for many cars are a few vectorised numpy operations; the hot
ones (table sampling, local projection, ray marching) are compiled loops
(hcsf.sim.kernels).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree

from hcsf.sim import kernels

Array = NDArray[np.float64]

#: Spacing of the precomputed track tables (metres).
TABLE_SPACING = 1.0
#: Resolution of the signed-distance grid used for ray casting (metres).
SDF_CELL = 1.0
#: Default number of table points searched around a car's previous index.
LOCAL_WINDOW = (-2, 6)
#: Margin (m) of the signed-distance grid around the track's bounding box.
SDF_PAD = 120.0


class TrackError(ValueError):
    """A track outline that cannot be driven (open, self-intersecting, degenerate).

    ``point`` is the index of the offending input point, when there is one.
    """

    def __init__(self, message: str, point: int | None = None) -> None:
        super().__init__(message)
        self.point = None if point is None else int(point)


@dataclass(frozen=True)
class Projection:
    """Frenet coordinates of points with respect to a track's centre line.

    Attributes
    ----------
    s : arc length along the centre line (m, in [0, length)).
    n : signed lateral offset, positive to the left of the driving direction (m).
    index : table index of the segment each point was projected on.
    heading : centre-line tangent direction at s (rad, world frame).
    """

    s: Array
    n: Array
    index: NDArray[np.int64]
    heading: Array


@dataclass
class Track:
    """A closed circuit given by a centre line and left/right widths.

    Parameters
    ----------
    x, y : centre-line points (m), closed loop, first point not repeated.
    width_left, width_right : distance from the centre line to the left/right edge (m).
    name : label shown by tools.
    reference_xy : optional reference (racing) line points; if omitted one is computed later.

    Examples
    --------
    >>> t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    >>> track = Track(100 * np.cos(t), 100 * np.sin(t), np.full(200, 5.0), np.full(200, 5.0))
    >>> round(track.length)
    628
    """

    x: ArrayLike
    y: ArrayLike
    width_left: ArrayLike
    width_right: ArrayLike
    name: str = "track"
    reference_xy: Array | None = None
    _sdf: tuple[Array, float, float] | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        x, y = np.asarray(self.x, float), np.asarray(self.y, float)
        wl, wr = np.asarray(self.width_left, float), np.asarray(self.width_right, float)
        _check_outline(x, y, wl, wr)
        seg = np.hypot(np.diff(x, append=x[0]), np.diff(y, append=y[0]))
        keep = seg > 1e-6
        x, y, wl, wr, seg = x[keep], y[keep], wl[keep], wr[keep], seg[keep]
        s_raw = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(s_raw[-1])
        n = max(round(self.length / TABLE_SPACING), 8)
        self.ds = self.length / n
        self.s = np.arange(n) * self.ds
        px = CubicSpline(s_raw, np.append(x, x[0]), bc_type="periodic")
        py = CubicSpline(s_raw, np.append(y, y[0]), bc_type="periodic")
        # Smooth the spline's noisy second derivative: curvature matters, jitter does not.
        self.cx, self.cy = px(self.s), py(self.s)
        dx, dy = px(self.s, 1), py(self.s, 1)
        self.heading = np.unwrap(np.arctan2(dy, dx))
        ddx, ddy = px(self.s, 2), py(self.s, 2)
        kappa = (dx * ddy - dy * ddx) / np.maximum(np.hypot(dx, dy) ** 3, 1e-9)
        self.curvature = gaussian_filter1d(kappa, sigma=4.0 / self.ds, mode="wrap")
        self.wl = np.interp(self.s, s_raw, np.append(wl, wl[0]))
        self.wr = np.interp(self.s, s_raw, np.append(wr, wr[0]))
        # Table of segments i -> i+1 (closed) used by the projection.
        self._ax, self._ay = self.cx, self.cy
        self._dx = np.roll(self.cx, -1) - self.cx
        self._dy = np.roll(self.cy, -1) - self.cy
        self._len2 = self._dx**2 + self._dy**2
        self._cos, self._sin = np.cos(self.heading), np.sin(self.heading)
        self._tree = cKDTree(np.column_stack([self.cx, self.cy]))
        self.n_points = n
        self._inv_ds = 1.0 / self.ds
        #: Racing lines computed for this track, by (car, grip); see core.racing_line.
        self.line_cache: dict[tuple[object, float], object] = {}

    # ------------------------------------------------------------------ queries
    def wrap_s(self, s: ArrayLike) -> Array:
        """Arc length wrapped into [0, length)."""
        return np.mod(np.asarray(s, float), self.length)

    def index_of(self, s: ArrayLike) -> NDArray[np.int64]:
        """Table index of the point at or before arc length ``s``."""
        return (self.wrap_s(s) / self.ds).astype(np.int64) % self.n_points

    def sample(self, table: Array, s: ArrayLike) -> Array:
        """Linear interpolation of a per-table-point quantity at arc length ``s`` (any lap)."""
        s = np.asarray(s, float)
        out = np.empty(s.shape)
        if s.ndim == 0 or not s.flags.c_contiguous:
            s = np.ascontiguousarray(s)
        if not (isinstance(table, np.ndarray) and table.dtype == np.float64):
            table = np.asarray(table, float)  # the track's own tables are float64 already
        kernels.sample_closed(table, s, self._inv_ds, out)
        return out if out.ndim else out[()]

    def curvature_at(self, s: ArrayLike) -> Array:
        """Centre-line curvature (1/m, positive turning left) at arc length ``s``."""
        return self.sample(self.curvature, s)

    def widths_at(self, s: ArrayLike) -> tuple[Array, Array]:
        """Left and right widths (m) at arc length ``s``."""
        return self.sample(self.wl, s), self.sample(self.wr, s)

    def heading_at(self, s: ArrayLike) -> Array:
        """Centre-line tangent direction (rad) at arc length ``s``."""
        i = self.index_of(s)
        return self.heading[i] + self.curvature[i] * (self.wrap_s(s) - self.s[i])

    def to_xy(self, s: ArrayLike, n: ArrayLike) -> tuple[Array, Array]:
        """World position of Frenet coordinates (s, n)."""
        s = self.wrap_s(s)
        n = np.asarray(n, float)
        i = self.index_of(s)
        f = (s - self.s[i]) / self.ds
        j = (i + 1) % self.n_points
        bx = self.cx[i] + f * self._dx[i]
        by = self.cy[i] + f * self._dy[i]
        nx = -(self._sin[i] * (1 - f) + self._sin[j] * f)
        ny = self._cos[i] * (1 - f) + self._cos[j] * f
        norm = np.hypot(nx, ny)
        return bx + n * nx / norm, by + n * ny / norm

    def closest_index(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.int64]:
        """Global nearest table point (k-d tree); use for resets, not per step."""
        _, i = self._tree.query(np.column_stack([np.ravel(x), np.ravel(y)]))
        return np.asarray(i, np.int64)

    def project(
        self,
        x: ArrayLike,
        y: ArrayLike,
        guess: ArrayLike | None = None,
        window: tuple[int, int] = LOCAL_WINDOW,
    ) -> Projection:
        """Frenet projection of points onto the centre line.

        Parameters
        ----------
        x, y : world positions (m), shape (N,).
        guess : previous table index per point; searched in ``guess + window``.
            Without it a global k-d tree search finds the start index.
        window : offsets (lo, hi) of table indices searched around the guess.
        """
        x = np.atleast_1d(np.asarray(x, float))
        y = np.atleast_1d(np.asarray(y, float))
        if guess is None:
            guess = self.closest_index(x, y)
        if not (  # the per-step call passes last step's indices: no conversion needed
            isinstance(guess, np.ndarray)
            and guess.dtype == np.int64
            and guess.shape == x.shape
            and guess.flags.c_contiguous
        ):
            guess = np.ascontiguousarray(np.broadcast_to(np.asarray(guess, np.int64), x.shape))
        i = np.empty(x.shape, np.int64)
        tk, n = np.empty(x.shape), np.empty(x.shape)
        kernels.project_local(
            self._ax, self._ay, self._dx, self._dy, self._len2,
            np.ascontiguousarray(x), np.ascontiguousarray(y), guess,
            int(window[0]), int(window[1]), i, tk, n,
        )  # fmt: skip
        s = self.s[i] + tk * self.ds
        heading = self.heading[i] + self.curvature[i] * tk * self.ds
        return Projection(s=np.mod(s, self.length), n=n, index=i, heading=heading)

    def edge_distance(self, s: ArrayLike, n: ArrayLike) -> Array:
        """Signed distance (m) from a point to the nearer track edge: > 0 on track."""
        wl, wr = self.widths_at(s)
        n = np.asarray(n, float)
        return np.minimum(wl - n, wr + n)

    def edge_distance_xy(self, x: ArrayLike, y: ArrayLike) -> Array:
        """Signed edge distance of world points (global search)."""
        p = self.project(x, y)
        return self.edge_distance(p.s, p.n)

    def normalized_position(self, s: ArrayLike) -> Array:
        """Normalised spline position in [0, 1): fraction of the lap from the start line."""
        return self.wrap_s(s) / self.length

    def borders(self) -> tuple[Array, Array]:
        """Left and right edge polylines, each shape (n_points, 2)."""
        lx, ly = self.to_xy(self.s, self.wl)
        rx, ry = self.to_xy(self.s, -self.wr)
        return np.column_stack([lx, ly]), np.column_stack([rx, ry])

    # ------------------------------------------------------------ ray casting
    def signed_distance_grid(self) -> tuple[Array, float, float]:
        """Signed edge-distance field on a regular grid (value, x0, y0), built once."""
        if self._sdf is None:
            self._sdf = _build_sdf(self)
        return self._sdf

    def cast_rays(
        self, x: Array, y: Array, angles: Array, max_range: float, iterations: int = 14
    ) -> Array:
        """Distance (m) along each ray to the track edge, by sphere tracing.

        Parameters
        ----------
        x, y : ray origins (N,).
        angles : world directions of the rays (N, R).
        max_range : rays longer than this are reported as ``max_range``.
        """
        grid, x0, y0 = self.signed_distance_grid()
        if max_range > SDF_PAD - 5.0:
            raise ValueError(f"max_range must be below {SDF_PAD - 5.0} m")
        angles = np.ascontiguousarray(angles, dtype=float)
        out = np.empty(angles.shape)
        kernels.march_rays(
            grid, x0, y0, SDF_CELL,
            np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(y, dtype=float),
            angles, float(max_range), int(iterations), out,
        )  # fmt: skip
        return out


def _check_outline(x: Array, y: Array, wl: Array, wr: Array) -> None:
    """Refuse outlines that no car can drive (reported to callers as TrackError)."""
    if x.ndim != 1 or x.shape != y.shape or x.shape != wl.shape or x.shape != wr.shape:
        raise TrackError("centre line and widths must be 1-D arrays of equal length")
    if x.shape[0] < 10:
        raise TrackError(f"a track needs at least 10 points, got {x.shape[0]}")
    for name, a in (("x", x), ("y", y), ("width_left", wl), ("width_right", wr)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise TrackError(f"{name} is not finite at point {bad[0]}", bad[0])
    bad = np.flatnonzero((wl + wr) <= 0.5)
    if bad.size:
        raise TrackError(f"track narrower than 0.5 m at point {bad[0]}", bad[0])
    gap = float(np.hypot(x[0] - x[-1], y[0] - y[-1]))
    spacing = np.hypot(np.diff(x), np.diff(y))
    if gap > max(5.0 * float(np.median(spacing)), 15.0):
        raise TrackError(
            f"outline is open: last point is {gap:.1f} m from the first", x.shape[0] - 1
        )
    hit = first_self_intersection(np.column_stack([x, y]))
    if hit is not None:
        raise TrackError(f"outline crosses itself between points {hit[0]} and {hit[1]}", hit[0])


def first_self_intersection(points: Array) -> tuple[int, int] | None:
    """First pair (i, j) of non-adjacent segments of a closed polyline that cross, or None."""
    a = points
    b = np.roll(points, -1, axis=0)
    seg = np.hypot(*(b - a).T)
    mid = 0.5 * (a + b)
    pairs = cKDTree(mid).query_pairs(r=float(seg.max()) * 1.01, output_type="ndarray")
    if pairs.size == 0:
        return None
    n = len(points)
    i, j = pairs[:, 0], pairs[:, 1]
    adjacent = (np.abs(i - j) <= 1) | (np.abs(i - j) == n - 1)
    i, j = i[~adjacent], j[~adjacent]
    if i.size == 0:
        return None
    p, r = a[i], b[i] - a[i]
    q, t = a[j], b[j] - a[j]
    denom = r[:, 0] * t[:, 1] - r[:, 1] * t[:, 0]
    qp = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        u1 = (qp[:, 0] * t[:, 1] - qp[:, 1] * t[:, 0]) / denom
        u2 = (qp[:, 0] * r[:, 1] - qp[:, 1] * r[:, 0]) / denom
    cross = (np.abs(denom) > 1e-12) & (u1 >= 0) & (u1 < 1) & (u2 >= 0) & (u2 < 1)
    if not cross.any():
        return None
    k = int(np.argmin(np.where(cross, np.minimum(i, j), n)))
    return int(min(i[k], j[k])), int(max(i[k], j[k]))


def _build_sdf(track: Track) -> tuple[Array, float, float]:
    """Rasterise the signed edge distance around the track (far cells are -50 m)."""
    lb, rb = track.borders()
    pts = np.vstack([lb, rb])
    pad = SDF_PAD
    x0, y0 = pts[:, 0].min() - pad, pts[:, 1].min() - pad
    x1, y1 = pts[:, 0].max() + pad, pts[:, 1].max() + pad
    nx = int(np.ceil((x1 - x0) / SDF_CELL)) + 1
    ny = int(np.ceil((y1 - y0) / SDF_CELL)) + 1
    gx, gy = np.meshgrid(x0 + np.arange(nx) * SDF_CELL, y0 + np.arange(ny) * SDF_CELL)
    gx, gy = gx.ravel(), gy.ravel()
    wmax = float(max(track.wl.max(), track.wr.max()))
    dist, idx = track._tree.query(
        np.column_stack([gx, gy]), distance_upper_bound=wmax + 10.0, workers=1
    )
    near = np.isfinite(dist)
    value = np.full(gx.shape, -50.0)
    if near.any():
        i = np.asarray(idx[near], np.int64)
        p = track.project(gx[near], gy[near], guess=i, window=(-2, 2))
        value[near] = track.edge_distance(p.s, p.n)
    return value.reshape(ny, nx).astype(np.float32), float(x0), float(y0)

"""Track geometry: arc length, curvature, Frenet projection, edges, rays."""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.sim.track import Track, TrackError


def circle(radius: float = 100.0, width: float = 5.0, n: int = 360) -> Track:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return Track(radius * np.cos(t), radius * np.sin(t), np.full(n, width), np.full(n, width))


def test_circle_length_and_curvature() -> None:
    track = circle(100.0)
    assert track.length == pytest.approx(2 * np.pi * 100.0, rel=1e-3)
    # Counter-clockwise: a left turn everywhere, radius 100 m.
    assert np.allclose(track.curvature, 0.01, rtol=2e-3)


def test_frenet_round_trip() -> None:
    track = circle(100.0)
    rng = np.random.default_rng(0)
    s = rng.uniform(0, track.length, 500)
    n = rng.uniform(-4.5, 4.5, 500)
    x, y = track.to_xy(s, n)
    p = track.project(x, y)
    ds = (p.s - s + track.length / 2) % track.length - track.length / 2
    assert np.abs(ds).max() < 0.05
    assert np.abs(p.n - n).max() < 0.01
    # The local search from the right guess gives the same answer as the global one.
    q = track.project(x, y, guess=p.index)
    assert np.allclose(q.n, p.n) and np.allclose(q.s, p.s)


@pytest.mark.parametrize("name", ["ring_ac", "silverstone_ac"])
def test_frenet_round_trip_on_a_track_file(name: str, request: pytest.FixtureRequest) -> None:
    """The default circuit read from its assetto_corsa_gym file, and the real Silverstone file."""
    track: Track = request.getfixturevalue(name)
    s = np.linspace(0, track.length, 300, endpoint=False)
    wl, wr = track.widths_at(s)
    n = 0.8 * np.where(np.arange(300) % 2 == 0, wl, -wr)
    x, y = track.to_xy(s, n)
    p = track.project(x, y)
    ds = (p.s - s + track.length / 2) % track.length - track.length / 2
    assert np.abs(ds).max() < 1.0
    assert np.abs(p.n - n).max() < 0.2


def test_edge_distance_signs() -> None:
    track = circle(100.0, width=5.0)
    # Radius 102 is 2 m left of the centre line (inside): 3 m from the left edge.
    x, y = np.array([0.0, 0.0, 0.0]), np.array([102.0, 100.0, 93.0])
    d = track.edge_distance_xy(x, y)
    assert d == pytest.approx([3.0, 5.0, -2.0], abs=0.02)


def test_normalized_position_and_closest_point() -> None:
    track = circle(100.0)
    s = track.length * 0.25
    x, y = track.to_xy(np.array([s]), np.array([1.0]))
    p = track.project(x, y)
    assert track.normalized_position(p.s)[0] == pytest.approx(0.25, abs=1e-3)
    cx, cy = track.to_xy(p.s, np.zeros(1))
    assert np.hypot(cx - x, cy - y)[0] == pytest.approx(1.0, abs=0.01)


def test_rays_hit_the_edges() -> None:
    track = circle(100.0, width=5.0)
    # At (100, 0) heading +y (tangent), a ray pointing outward (-90 deg) meets the edge at 5 m.
    x, y = np.array([100.0]), np.array([0.0])
    d = track.cast_rays(x, y, np.array([[0.0, np.pi]]), max_range=50.0)
    assert d[0, 0] == pytest.approx(5.0, abs=1.0)
    assert d[0, 1] == pytest.approx(5.0, abs=1.0)


def test_outline_errors() -> None:
    t = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    with pytest.raises(TrackError, match="at least 10"):
        Track(t[:5], t[:5], t[:5], t[:5])
    x = 100 * np.cos(t)
    x[7] = np.nan
    with pytest.raises(TrackError, match="not finite at point 7"):
        Track(x, 100 * np.sin(t), np.full(50, 5.0), np.full(50, 5.0))
    half = np.linspace(0, np.pi, 50)
    with pytest.raises(TrackError, match="open"):
        Track(100 * np.cos(half), 100 * np.sin(half), np.full(50, 5.0), np.full(50, 5.0))
    # A figure eight crosses itself at the origin.
    eight_x, eight_y = 100 * np.sin(t), 100 * np.sin(t) * np.cos(t)
    with pytest.raises(TrackError, match="crosses itself"):
        Track(eight_x, eight_y, np.full(50, 5.0), np.full(50, 5.0))


def test_sample_keeps_the_shape_of_its_arc_lengths() -> None:
    track = circle(100.0)
    one = track.curvature_at(12.5)  # a number in, a number out
    assert np.ndim(one) == 0 and float(one) == pytest.approx(0.01, rel=2e-3)
    grid = np.linspace(0.0, 2 * track.length, 12).reshape(3, 4)  # any lap, any shape
    assert track.curvature_at(grid).shape == (3, 4)
    strided = grid[:, ::2]  # not contiguous: sampled like a copy of it
    np.testing.assert_array_equal(track.curvature_at(strided), track.curvature_at(strided.copy()))

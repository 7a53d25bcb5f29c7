"""Racing line and speed profile: inside the track, within grip, with brake zones."""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.sim.raceline import BRAKE, compute_racing_line, speed_profile
from hcsf.sim.track import Track
from hcsf.sim.vehicle import GT3, ROADSTER, grip_limits


@pytest.fixture(scope="module")
def line(ring: Track):
    return compute_racing_line(ring, GT3)


def test_line_stays_inside(line, ring: Track) -> None:
    assert np.all(line.offset <= ring.wl - 1.0)
    assert np.all(line.offset >= -ring.wr + 1.0)


def test_line_is_faster_than_the_centre_line(line, ring: Track) -> None:
    v, _ = speed_profile(np.full(ring.n_points, ring.ds), ring.curvature, GT3, grip=0.95)
    centre_time = float(np.sum(ring.ds / v))
    assert line.lap_time < 0.97 * centre_time


def test_speed_within_grip(line) -> None:
    lateral = line.speed**2 * np.abs(line.curvature)
    assert np.all(lateral <= grip_limits(GT3, line.speed)[0] + 0.2)


def test_brake_segments_before_corners(line, ring: Track) -> None:
    segs = line.segments()
    kinds = {k for _, _, k in segs}
    assert {"accelerate", "brake"} <= kinds
    # The slowest point (the hairpin) is reached by braking.
    i = int(np.argmin(line.speed))
    assert line.phase[(i - 20) % line.phase.size] == BRAKE
    assert segs[0][0] == 0.0 and segs[-1][1] == pytest.approx(ring.length)


def test_gt3_laps_faster_than_roadster(line, ring: Track) -> None:
    slow = compute_racing_line(ring, ROADSTER)
    assert 80.0 < line.lap_time < slow.lap_time < 160.0


def test_reference_line_from_the_default_circuits_file(ring_ac: Track) -> None:
    line = compute_racing_line(ring_ac, GT3)
    p = ring_ac.project(line.x[::50], line.y[::50])
    ref = ring_ac.project(ring_ac.reference_xy[::50, 0], ring_ac.reference_xy[::50, 1])
    order = np.argsort(p.s)
    assert np.median(np.abs(np.interp(ref.s, p.s[order], p.n[order]) - ref.n)) < 0.5
    assert 80.0 < line.lap_time < 110.0


def test_reference_line_from_file(silverstone_ac: Track) -> None:
    line = compute_racing_line(silverstone_ac, GT3)
    p = silverstone_ac.project(line.x[::50], line.y[::50])
    ref = silverstone_ac.project(
        silverstone_ac.reference_xy[::50, 0], silverstone_ac.reference_xy[::50, 1]
    )
    # The line follows the file's racing line (offsets agree at matching s).
    order = np.argsort(p.s)
    assert np.median(np.abs(np.interp(ref.s, p.s[order], p.n[order]) - ref.n)) < 0.5
    assert 110.0 < line.lap_time < 140.0  # GT3 lap of Silverstone is about two minutes


def test_closest_point_on_the_line(line, ring: Track) -> None:
    s0 = np.array([500.0, 2500.0])
    x, y = ring.to_xy(s0, line.offset_at(s0) + 2.0)  # 2 m beside the line
    s, px, py, heading = line.closest_point(x, y)
    assert s == pytest.approx(s0, abs=0.5)
    assert np.hypot(px - x, py - y) == pytest.approx([2.0, 2.0], abs=0.2)
    assert np.allclose(np.cos(heading), np.cos(line.heading[ring.index_of(s0)]), atol=0.02)

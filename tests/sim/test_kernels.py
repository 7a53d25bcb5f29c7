"""The compiled kernels against plain references: brute-force geometry and the vehicle's laws."""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.sim import kernels
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.vehicle import GT3, ROADSTER, ParamTable, VehicleState, substep


def test_sampling_interpolates_a_closed_table_on_any_lap(ring) -> None:
    rng = np.random.default_rng(0)
    s = rng.uniform(-2 * ring.length, 3 * ring.length, (40, 3))
    closed_s = np.append(ring.s, ring.length)
    closed = np.append(ring.curvature, ring.curvature[0])
    expected = np.interp(np.mod(s, ring.length), closed_s, closed)
    assert np.allclose(ring.sample(ring.curvature, s), expected, atol=1e-12)
    assert ring.sample(ring.curvature, 12.5) == pytest.approx(np.interp(12.5, closed_s, closed))


def test_local_projection_finds_the_nearest_segment_of_its_window(ring) -> None:
    rng = np.random.default_rng(1)
    guess = rng.integers(0, ring.n_points, 300)
    x = ring.cx[guess] + rng.normal(0, 4, 300)
    y = ring.cy[guess] + rng.normal(0, 4, 300)
    p = ring.project(x, y, guess=guess, window=(-3, 3))
    # Brute force: distance to every segment of the window.
    for k in range(300):
        segs = (guess[k] + np.arange(-3, 4)) % ring.n_points
        a = np.column_stack([ring.cx[segs], ring.cy[segs]])
        b = np.column_stack(
            [ring.cx[(segs + 1) % ring.n_points], ring.cy[(segs + 1) % ring.n_points]]
        )
        d = b - a
        t = np.clip(((np.array([x[k], y[k]]) - a) * d).sum(1) / (d * d).sum(1), 0, 1)
        dist = np.hypot(*(a + t[:, None] * d - [x[k], y[k]]).T)
        assert p.index[k] == segs[np.argmin(dist)]
        # n is the signed offset from the nearest segment's line (+ = left of it).
        m = np.argmin(dist)
        r = np.array([x[k], y[k]]) - a[m]
        cross = d[m, 0] * r[1] - d[m, 1] * r[0]
        assert p.n[k] == pytest.approx(cross / np.hypot(*d[m]), abs=1e-9)


def test_rays_stop_at_the_first_edge_cell(ring) -> None:
    grid, x0, y0 = ring.signed_distance_grid()
    rng = np.random.default_rng(2)
    i = rng.integers(0, ring.n_points, 50)
    x, y = ring.cx[i], ring.cy[i]
    angles = rng.uniform(-np.pi, np.pi, (50, 11))
    d = ring.cast_rays(x, y, angles, max_range=100.0, iterations=64)
    # Walk each ray in 5 cm steps through the same grid to its first cell off the track.
    # Sphere tracing never stops short of it, and overshoots by less than the grid's
    # resolution allows (a cell's value holds for its centre, not every point of it).
    overshoot = []
    for k in range(50):
        for j in range(11):
            steps = np.arange(0.0, 100.0, 0.05)
            cx = ((x[k] - x0) + 0.5 + np.cos(angles[k, j]) * steps).astype(int)
            cy = ((y[k] - y0) + 0.5 + np.sin(angles[k, j]) * steps).astype(int)
            off = np.flatnonzero(grid[cy, cx] <= 0.0)
            overshoot.append(d[k, j] - (steps[off[0]] if off.size else 100.0))
    assert min(overshoot) > -0.05
    assert max(overshoot) < 2.5 and np.median(overshoot) < 0.3


def test_parallel_boxes_gap_is_their_distance() -> None:
    # Ego at the origin heading +x; its opponent 10 m ahead and one 3 m to the left.
    state = np.zeros((11, 3))
    state[0, 1], state[1, 2] = 10.0, 3.0
    half = np.array([[2.3, 1.0], [2.0, 0.9], [2.0, 0.9]])
    gap, dist, row = np.empty(1), np.empty(1), np.empty(1, np.int64)
    kernels.opponent_relations(state, half, 1, 2, gap, dist, row)
    assert gap[0] == pytest.approx(3.0 - 1.0 - 0.9)  # side by side: 1.1 m apart
    assert dist[0] == pytest.approx(3.0) and row[0] == 2


def test_many_substeps_in_one_call_equal_one_call_each() -> None:
    cars = [GT3, ROADSTER] * 3
    p = ParamTable(cars)
    a, b = VehicleState(6), VehicleState(6)
    for st in (a, b):
        st.vx = np.linspace(0.0, 70.0, 6)
        st.yaw = np.linspace(-3.0, 3.0, 6)
    steer, throttle, brake = np.linspace(-1, 1, 6), np.full(6, 0.7), np.full(6, 0.1)
    substep(a, p, steer, throttle, brake, 1 / 120, n=30)
    for _ in range(30):
        substep(b, p, steer, throttle, brake, 1 / 120)
    assert np.array_equal(a.data, b.data)


def test_one_car_and_a_batch_step_alike(ring) -> None:
    # The compiled loop treats every car alone: car 3 of a batch of 8 is a batch of 1.
    batch = BatchedRaceCore(ring, 8, CoreConfig(n_opponents=1), seed=0)
    batch.reset(start_s=np.arange(8) * 300.0)
    one = BatchedRaceCore(ring, 1, CoreConfig(n_opponents=1), seed=0)
    one.reset(start_s=900.0)
    one.restore([0], batch.snapshot([3]))
    rng = np.random.default_rng(3)
    for _ in range(120):
        a = rng.uniform(-1, 1, (8, 3))
        obs8 = batch.step(a)[0]
        obs1 = one.step(a[3:4])[0]
        assert np.array_equal(obs8[3], obs1[0])

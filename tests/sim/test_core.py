"""The batched core: determinism, margin, failure, reset, termination, laps."""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.sim.controls import NEUTRAL
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.drivers import ExpertDriver
from hcsf.sim.track import Track


def drive(core: BatchedRaceCore, steps: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        obs, reward, term, trunc, info = core.step(rng.uniform(-1, 1, (core.n, 3)))
        out.append(np.concatenate([obs.ravel(), reward, info["margin"]]))
        done = np.flatnonzero(term | trunc)
        core.reset_envs(done)
    return out


def test_deterministic_under_a_seed(ring: Track) -> None:
    runs = []
    for _ in range(2):
        core = BatchedRaceCore(ring, 3, seed=11)
        core.reset()
        runs.append(drive(core, 60, seed=5))
    assert all(np.array_equal(a, b) for a, b in zip(*runs, strict=True))
    other = BatchedRaceCore(ring, 3, seed=12)
    other.reset()
    assert not np.array_equal(drive(other, 60, seed=5)[-1], runs[0][-1])


def test_batch_rows_match_single_runs(ring: Track) -> None:
    cfg = CoreConfig(n_opponents=0)
    batch = BatchedRaceCore(ring, 2, cfg, seed=0)
    batch.reset()
    single = BatchedRaceCore(ring, 1, cfg, seed=0)
    single.reset()
    action = np.array([[0.3, 1.0, -1.0], [0.3, 1.0, -1.0]])
    for _ in range(30):
        ob_b, *_ = batch.step(action)
        ob_s, *_ = single.step(action[:1])
    assert np.allclose(ob_b[0], ob_s[0]) and np.allclose(ob_b[1], ob_s[0])


def test_opponent_gap_can_be_set_per_environment(ring: Track) -> None:
    core = BatchedRaceCore(ring, 3, CoreConfig(n_opponents=2, opponent_spacing=30.0), seed=0)
    core.reset(start_s=100.0, opponent_gap=[40.0, 55.0, 70.0])
    opp_s = core.s[3:].reshape(3, 2)
    assert np.allclose(opp_s - 100.0, [[40.0, 70.0], [55.0, 85.0], [70.0, 100.0]], atol=1e-6)
    with pytest.raises(ValueError, match="opponent_gap must be finite"):
        core.reset(opponent_gap=[40.0, np.nan, 70.0])


def test_nan_action_is_refused_and_state_untouched(ring: Track) -> None:
    core = BatchedRaceCore(ring, 2, seed=0)
    core.reset()
    before = (core.state.x.copy(), core.controls.copy())
    with pytest.raises(ValueError, match="NaN"):
        core.step(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]]))
    assert np.array_equal(core.state.x, before[0]) and np.array_equal(core.controls, before[1])
    core.step(np.array([[5.0, 5.0, -5.0], [0.0, 0.0, 0.0]]))  # clipped, not refused
    assert core.controls[0, 1] == pytest.approx(-0.6)


def test_leaving_the_track_fails_and_resets_to_the_closest_point(ring: Track) -> None:
    core = BatchedRaceCore(ring, 1, CoreConfig(n_opponents=0), seed=0)
    core.reset()
    failed = None
    for _ in range(400):  # full throttle with the wheel turned: off the track
        _, _, term, _, info = core.step(np.array([[1.0, 1.0, -1.0]]))
        assert (info["margin"][0] < 0) == bool(info["failure"][0])
        if term[0]:
            failed = info
            break
    assert failed is not None and failed["failure"][0] and failed["out_of_track"][0]
    assert failed["margin"][0] == pytest.approx(failed["edge_distance"][0])
    s_fail = failed["s"][0]
    core.reset_envs([0])
    assert core.state.speed[0] == 0.0
    assert core.controls[0].tolist() == NEUTRAL.tolist()
    assert abs(core.s[0] - s_fail) < 3.0
    assert abs(core.n_lat[0] - core.line.offset_at(core.s[:1])[0]) < 0.05


def test_stationary_too_long_terminates(ring: Track) -> None:
    cfg = CoreConfig(n_opponents=0, stationary_seconds=2.0)
    core = BatchedRaceCore(ring, 1, cfg, seed=0)
    core.reset()
    steps = 0
    while steps < 100:
        _, _, term, _, info = core.step(np.zeros((1, 3)))
        steps += 1
        if term[0]:
            break
    assert info["stationary"][0] and not info["failure"][0]
    assert steps == 60


def test_truncation_after_max_steps(ring: Track) -> None:
    core = BatchedRaceCore(ring, 1, CoreConfig(n_opponents=0, max_episode_steps=5), seed=0)
    core.reset()
    flags = [core.step(np.array([[0.0, 1.0, -1.0]]))[3][0] for _ in range(5)]
    assert flags == [False, False, False, False, True]


def test_collision_with_an_opponent(ring: Track) -> None:
    core = BatchedRaceCore(ring, 1, seed=0)
    core.reset()
    # Drop the opponent 3 m ahead of the ego, overlapping its box.
    core.state.x[1], core.state.y[1] = (
        core.state.x[0] + 3.0 * np.cos(core.state.yaw[0]),
        (core.state.y[0] + 3.0 * np.sin(core.state.yaw[0])),
    )
    core.state.yaw[1] = core.state.yaw[0]
    _, _, term, _, info = core.step(np.zeros((1, 3)))
    assert info["collision"][0] and info["failure"][0] and term[0]
    # Parallel boxes: the gap is minus the overlap of the lengths (4.6/2 + 3.95/2 - 3).
    assert info["opponent_distance"][0] == pytest.approx(-(2.3 + 1.975 - 3.0), abs=0.05)
    assert info["margin"][0] == info["opponent_distance"][0]


def test_expert_laps_cleanly(ring: Track) -> None:
    core = BatchedRaceCore(ring, 1, CoreConfig(n_opponents=0), seed=0)
    core.reset()
    expert = ExpertDriver(core.line)
    for _ in range(30 * 110):
        _, _, term, _, info = core.step(expert.action(core.view(), core.controls[:1]))
        assert not term[0]
        if info["lap_completed"][0]:
            break
    assert info["lap_completed"][0] and info["lap_clean"][0]
    assert 85.0 < info["last_lap_time"][0] < 110.0


@pytest.mark.parametrize("opponents", [0, 2])
def test_a_snapshot_replays_in_another_core(ring: Track, opponents: int) -> None:
    cfg = CoreConfig(n_opponents=opponents)
    a = BatchedRaceCore(ring, 4, cfg, seed=1)
    a.reset(seed=1)
    driver = ExpertDriver(a.line)
    for _ in range(60):
        a.step(driver.action(a.view(), a.controls[:4]))
    snap = a.snapshot([1, 3])
    # Into rows 2 and 0 of a core of three environments that drove elsewhere.
    b = BatchedRaceCore(ring, 3, cfg, seed=9)
    b.reset(seed=9)
    b.restore([2, 0], snap)
    np.testing.assert_array_equal(b.observe()[[2, 0]], a.observe()[[1, 3]])
    for _ in range(30):
        act_a = driver.action(a.view(), a.controls[:4])
        act_b = driver.action(b.view(), b.controls[:3])
        obs_a, *_ = a.step(act_a)
        obs_b, *_ = b.step(act_b)
    np.testing.assert_allclose(obs_b[[2, 0]], obs_a[[1, 3]], rtol=0, atol=1e-9)


def test_a_snapshot_of_another_race_layout_is_refused(ring: Track) -> None:
    a = BatchedRaceCore(ring, 2, CoreConfig(n_opponents=1), seed=0)
    a.reset()
    b = BatchedRaceCore(ring, 2, CoreConfig(n_opponents=2), seed=0)
    b.reset()
    with pytest.raises(ValueError, match="snapshot holds"):
        b.restore([0], a.snapshot([0]))


@pytest.mark.parametrize("opponents", [0, 2])
def test_margin_terms_are_the_step_infos_terms(ring: Track, opponents: int) -> None:
    core = BatchedRaceCore(ring, 3, CoreConfig(n_opponents=opponents), seed=2)
    core.reset(seed=2)
    edge, gap = core.margin_terms()
    assert (edge > 0).all() and (gap > 0).all()  # at rest on the line, opponents ahead
    for _ in range(20):
        _, _, _, _, info = core.step(np.tile([0.2, 1.0, -1.0], (3, 1)))
    edge, gap = core.margin_terms()
    np.testing.assert_array_equal(edge, info["edge_distance"])
    np.testing.assert_array_equal(gap, info["opponent_distance"])

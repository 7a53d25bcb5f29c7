"""The paper's warmup and initialization phases, on real simulator cars."""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.safety.training.config import TrainConfig
from hcsf.safety.training.phases import INIT, TRAIN, WARMUP, Phases, warmup_policies
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.drivers import ExpertDriver
from hcsf.sim.raceline import RacingLine
from hcsf.sim.track_io import default_circuit


def _info(n: int, opp: float = 100.0, brake: float = -1.0, speed: float = 20.0) -> dict:
    controls = np.tile([0.0, 0.0, brake], (n, 1))
    return {
        "opponent_distance": np.full(n, opp),
        "controls": controls,
        "speed": np.full(n, speed),
    }


def test_episode_parameters_follow_the_papers_probabilities() -> None:
    cfg = TrainConfig()
    ph = Phases(cfg, 20_000, np.random.default_rng(0), 30.0)
    assert (ph.phase == WARMUP).all()
    assert ph.overtake.mean() == pytest.approx(0.6, abs=0.02)
    assert ph.brake_gate.mean() == pytest.approx(0.4, abs=0.02)
    assert ph.full_throttle.mean() == pytest.approx(0.4, abs=0.02)
    assert np.bincount(ph.scheme, minlength=3) / 20_000 == pytest.approx([0.3, 0.3, 0.4], abs=0.02)
    assert ph.warmup_len.min() >= 0 and ph.warmup_len.max() < 25 * 30
    assert ph.d_opponent.min() >= 6.0 and ph.d_opponent.max() <= 36.0


def test_warmup_ends_early_near_an_opponent_with_probability_p_opponent() -> None:
    cfg = TrainConfig(warmup_max_s=25.0, warmup_p_brake_episode=0.0)
    n = 20_000
    ph = Phases(cfg, n, np.random.default_rng(1), 30.0)
    ph.warmup_len[:] = 10_000  # no time-out in this test
    ph.advance(_info(n, opp=5.0), np.zeros(0, np.int64), np.zeros(0))  # within d_min = 6 m
    assert (ph.phase == INIT).mean() == pytest.approx(0.25, abs=0.02)
    far = Phases(cfg, n, np.random.default_rng(2), 30.0)
    far.warmup_len[:] = 10_000
    far.advance(_info(n, opp=40.0), np.zeros(0, np.int64), np.zeros(0))  # beyond d_max
    assert (far.phase == WARMUP).all()


def test_heavy_braking_ends_warmup_only_in_gated_episodes_and_above_the_speed() -> None:
    cfg = TrainConfig(warmup_p_opponent=0.0)
    n = 20_000
    ph = Phases(cfg, n, np.random.default_rng(3), 30.0)
    ph.warmup_len[:] = 10_000
    ph.advance(_info(n, brake=0.9, speed=45.0), np.zeros(0, np.int64), np.zeros(0))
    ended = ph.phase == INIT
    assert not ended[~ph.brake_gate].any()
    assert ended[ph.brake_gate].mean() == pytest.approx(0.25, abs=0.03)
    slow = Phases(cfg, n, np.random.default_rng(4), 30.0)
    slow.warmup_len[:] = 10_000
    slow.advance(_info(n, brake=0.9, speed=35.0), np.zeros(0, np.int64), np.zeros(0))
    assert (slow.phase == WARMUP).all()


def _in_init(cfg: TrainConfig, n: int, seed: int = 5) -> Phases:
    ph = Phases(cfg, n, np.random.default_rng(seed), 30.0)
    ph.phase[:] = INIT
    return ph


def test_initialization_ends_with_p_term_once_q_is_below_the_threshold() -> None:
    cfg = TrainConfig()
    n = 10_000
    obs = np.zeros((n, 133))
    ph = _in_init(cfg, n)
    rows, _, q = ph.init_actions(obs, lambda o, a: np.full(a.shape[:2], 1.5))  # below 2
    ph.advance(_info(n), rows, q)
    assert (ph.phase == TRAIN).mean() == pytest.approx(0.2, abs=0.02)
    safe = _in_init(cfg, n)
    rows, _, q = safe.init_actions(obs, lambda o, a: np.full(a.shape[:2], 2.5))  # above 2
    safe.advance(_info(n), rows, q)
    assert (safe.phase == INIT).all()


def test_adversarial_action_minimises_q_and_full_throttle_mode_pins_the_pedals() -> None:
    cfg = TrainConfig(init_p_adversarial=1.0, init_p_random=0.0, init_p_mixed=0.0)
    n = 500
    ph = _in_init(cfg, n)

    def q_steer(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return actions[..., 0]  # Q grows with the steering action: the minimiser steers right

    rows, act, q = ph.init_actions(np.zeros((n, 133)), q_steer)
    assert rows.size == n
    assert np.allclose(q, act[:, 0]) and act[:, 0].mean() < -0.8
    ft = ph.full_throttle
    assert (act[ft, 1] == 1.0).all() and (act[ft, 2] == -1.0).all()
    assert (act[~ft, 1] < 1.0).all()


def test_warmup_drives_real_cars_with_the_expert_policies() -> None:
    cfg = TrainConfig()
    core = BatchedRaceCore(default_circuit(), 6, CoreConfig(n_opponents=1), seed=0)
    core.reset(seed=0)
    ph = Phases(cfg, 6, np.random.default_rng(0), 30.0)
    ph.warmup_len[:] = 10_000
    policies = warmup_policies(cfg, core.line, 6, seed=0)
    assert isinstance(policies.nominal, ExpertDriver) and not policies.novices
    for _ in range(90):
        _, _, terminated, _, info = core.step(ph.warmup_actions(core, policies))
        assert not terminated.any()
    # Three seconds of expert driving from rest; an overtaking car may be following its opponent.
    assert (info["speed"] > 5.0).all() and np.median(info["speed"]) > 20.0


def test_the_papers_warmup_has_no_novices() -> None:
    ph = Phases(TrainConfig(), 1_000, np.random.default_rng(0), 30.0)
    assert (ph.novice == 0).all()
    assert not warmup_policies(TrainConfig(), default_circuit_line(), 4, seed=0).novices


def test_novice_warmups_follow_their_probability_and_skills() -> None:
    cfg = TrainConfig(warmup_p_novice=0.3, warmup_novice_skills=(1, 2))
    ph = Phases(cfg, 20_000, np.random.default_rng(5), 30.0)
    assert (ph.novice > 0).mean() == pytest.approx(0.3, abs=0.02)
    assert set(np.unique(ph.novice)) == {0, 1, 2}
    assert (ph.novice == 1).sum() / (ph.novice > 0).sum() == pytest.approx(0.5, abs=0.03)
    policies = warmup_policies(cfg, default_circuit_line(), 8, seed=0)
    assert sorted(policies.novices) == [1, 2]
    assert all(d.skill == k and d.n == 8 for k, d in policies.novices.items())


def test_a_novice_warmup_drives_real_cars_slower_than_the_experts() -> None:
    speeds = {}
    for p_novice in (0.0, 1.0):
        cfg = TrainConfig(warmup_p_novice=p_novice, warmup_novice_skills=(1,), warmup_p_overtake=0)
        core = BatchedRaceCore(default_circuit(), 6, CoreConfig(n_opponents=0), seed=0)
        core.reset(seed=0)
        ph = Phases(cfg, 6, np.random.default_rng(0), 30.0)
        ph.warmup_len[:] = 10_000
        policies = warmup_policies(cfg, core.line, 6, seed=0)
        for _ in range(240):
            _, _, terminated, _, info = core.step(ph.warmup_actions(core, policies))
            assert not terminated.any()
        speeds[p_novice] = np.median(info["speed"])
        if p_novice:
            # A car that starts a new episode is a new drive for the novice too.
            policies.reset(np.array([2]))
            assert policies.novices[1].out[2].tolist() == [0.0, -1.0, -1.0]
            assert policies.novices[1].out[3].tolist() != [0.0, -1.0, -1.0]
    # Skill 1 aims for 84% of the racing line's speed; the expert for all of it.
    assert 5.0 < speeds[1.0] < speeds[0.0]


def default_circuit_line() -> RacingLine:
    """The racing line of the default circuit."""
    return BatchedRaceCore(default_circuit(), 1).line


def test_novices_are_seeded_by_the_run_and_the_step_it_starts_at() -> None:
    cfg = TrainConfig(warmup_p_novice=1.0, warmup_novice_skills=(1,))
    line = default_circuit_line()

    def late_braking(seed: list[int]) -> np.ndarray:
        return warmup_policies(cfg, line, 8, seed=seed).novices[1].late

    # The same run start draws the same novices; a resumed run (another step) new ones.
    assert np.array_equal(late_braking([0, 0]), late_braking([0, 0]))
    assert not np.array_equal(late_braking([0, 0]), late_braking([0, 1_685_536]))

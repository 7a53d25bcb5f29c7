"""Gymnasium single and vector environments over the batched core."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from hcsf.sim.core import CoreConfig
from hcsf.sim.drivers import ExpertDriver
from hcsf.sim.env import RaceEnv, RaceVectorEnv
from hcsf.sim.track import Track


@pytest.mark.filterwarnings("ignore:.*Box observation space m.* value is .*infinity")
def test_passes_the_gymnasium_checker(ring: Track) -> None:
    # The observation is unbounded on purpose (speeds, distances); the checker only warns.
    check_env(RaceEnv(ring, seed=0), skip_render_check=True)


def test_step_api_and_info(ring: Track) -> None:
    env = RaceEnv(ring, seed=1)
    obs, info = env.reset()
    assert obs.shape == (133,) and obs.dtype == np.float32
    obs, reward, terminated, truncated, info = env.step(np.array([0.0, 1.0, -1.0]))
    for key in (
        "margin",
        "out_of_track",
        "collision",
        "x",
        "y",
        "z",
        "speed",
        "opponent_distance",
        "lap",
        "lap_time",
    ):
        assert key in info, key
    assert isinstance(reward, float) and not terminated and not truncated
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0.0, 0.0]))


def test_same_seed_same_episode(ring: Track) -> None:
    def rollout(seed: int) -> np.ndarray:
        env = RaceEnv(ring, seed=seed)
        env.reset()
        rng = np.random.default_rng(0)
        return np.stack([env.step(rng.uniform(-1, 1, 3))[0] for _ in range(40)])

    assert np.array_equal(rollout(4), rollout(4))


def test_reset_after_failure_is_at_the_closest_point(ring: Track) -> None:
    env = RaceEnv(ring, seed=0, config=CoreConfig(n_opponents=0))
    env.reset()
    for _ in range(400):
        _, _, terminated, _, info = env.step(np.array([1.0, 1.0, -1.0]))
        if terminated:
            break
    assert terminated and info["failure"]
    _, reset_info = env.reset()
    assert abs(reset_info["s"] - info["s"]) < 3.0
    assert env.core.state.speed[0] == 0.0
    # An explicit start position overrides it.
    _, reset_info = env.reset(options={"s": 1000.0})
    assert reset_info["s"] == pytest.approx(1000.0, abs=0.5)


def test_vector_env_autoresets_in_the_same_step(ring: Track) -> None:
    env = RaceVectorEnv(4, ring, seed=0)
    obs, _ = env.reset()
    assert obs.shape == (4, 133)
    actions = np.tile([1.0, 1.0, -1.0], (4, 1))
    actions[1] = [0.0, 0.0, 1.0]  # this one stays parked
    for _ in range(400):
        obs, _reward, terminated, _truncated, info = env.step(actions)
        if terminated.any():
            break
    assert terminated[0] and not terminated[1]
    assert info["_final_obs"][0] and not info["_final_obs"][1]
    # The returned observation is the fresh one: at rest, on the reference path.
    assert obs[0, 0] == 0.0 and info["final_obs"][0, 0] > 0.0
    assert env.core.state.speed[0] == 0.0


def test_expert_drives_the_vector_env(ring: Track) -> None:
    env = RaceVectorEnv(2, ring, seed=0, config=CoreConfig(n_opponents=0))
    env.reset()
    expert = ExpertDriver(env.core.line)
    for _ in range(300):
        _, _, terminated, _, info = env.step(expert.action(env.core.view(), env.core.controls[:2]))
        assert not terminated.any()
    assert np.all(info["speed"] > 30.0)


def test_vector_env_is_deterministic(ring: Track) -> None:
    def run() -> np.ndarray:
        env = RaceVectorEnv(3, ring, seed=7)
        env.reset()
        rng = np.random.default_rng(2)
        return np.stack([env.step(rng.uniform(-1, 1, (3, 3)))[0] for _ in range(50)])

    assert np.array_equal(run(), run())


@pytest.mark.parametrize("name", ["ring_ac", "silverstone_ac"])
def test_runs_on_an_assetto_corsa_track_file(name: str, request: pytest.FixtureRequest) -> None:
    """The default circuit read from its assetto_corsa_gym file, and the real Silverstone file."""
    env = RaceEnv(request.getfixturevalue(name), seed=0, config=CoreConfig(n_opponents=0))
    obs, _ = env.reset()
    expert = ExpertDriver(env.core.line)
    for _ in range(300):
        obs, _, terminated, _, info = env.step(expert.action(env.view(), env.core.controls[:1])[0])
        assert not terminated
    assert info["speed"] > 30.0 and np.isfinite(obs).all()

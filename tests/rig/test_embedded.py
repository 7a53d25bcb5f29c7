"""The embedded rig behind the Rig interface: observe, apply, reset, telemetry, close."""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np
import pytest

from hcsf.rig import EmbeddedRig, Rig, RigState, SyntheticInput, Telemetry, human_action
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.observation import OBS_DIM, index
from hcsf.sim.track import Track


@pytest.fixture
def rig(ring: Track) -> EmbeddedRig:
    return EmbeddedRig(ring, seed=3)


def test_is_a_rig_with_the_133_value_observation(rig: EmbeddedRig) -> None:
    assert isinstance(rig, Rig)
    state = rig.observe()
    assert isinstance(state, RigState)
    assert state.obs.shape == (OBS_DIM,) == (133,)
    assert state.obs.dtype == np.float32
    assert state.speed == 0.0 and state.lap == 0 and not state.failure
    np.testing.assert_array_equal(state.controls, [0.0, -1.0, -1.0])
    assert 0.0 < state.margin == min(state.edge_distance, state.opponent_distance)
    assert rig.control_hz == 30.0


def test_apply_moves_the_car_at_the_rate_limit(rig: EmbeddedRig) -> None:
    before = rig.observe()
    rig.apply([1.0, 1.0, -1.0])  # full increments: steer 0.09375, throttle 0.4 per step
    after = rig.observe()
    assert after.seq == before.seq + 1
    np.testing.assert_allclose(after.controls, [0.09375, -0.6, -1.0])
    assert after.obs[index("steer")] == pytest.approx(0.09375)
    assert after.time == pytest.approx(1 / 30)
    with pytest.raises(ValueError, match="NaN"):
        rig.apply([np.nan, 0.0, 0.0])
    assert rig.observe() is after  # nothing moved


def test_steps_match_the_core_bit_for_bit(ring: Track) -> None:
    rig = EmbeddedRig(ring, seed=5)
    core = BatchedRaceCore(ring, 1, CoreConfig(max_episode_steps=None), seed=5)
    obs = core.reset(seed=5)
    np.testing.assert_array_equal(rig.observe().obs, obs[0].astype(np.float32))
    for k in range(60):
        a = np.array([0.1 * np.sin(k / 5), 1.0, -1.0])
        rig.apply(a)
        obs, _, _, _, info = core.step(a[None, :])
        state = rig.observe()
        np.testing.assert_array_equal(state.obs, obs[0].astype(np.float32))
        assert state.margin == info["margin"][0]
        assert state.speed == info["speed"][0]


def test_reset_puts_the_car_at_rest_on_the_reference_path(rig: EmbeddedRig) -> None:
    driver = SyntheticInput.of_skill(rig, 3, seed=0)
    for _ in range(150):
        rig.apply(human_action(driver, rig.observe()))
    moving = rig.observe()
    assert moving.speed > 10.0
    state = rig.reset()
    assert state is rig.observe()
    assert state.seq > moving.seq  # never reset: a runner tells fresh from repeated
    assert state.speed == 0.0
    assert abs(state.obs[index("gap_to_reference")]) < 1e-6
    np.testing.assert_array_equal(state.controls, [0.0, -1.0, -1.0])
    assert state.time == moving.time  # the clock runs on across a reset
    np.testing.assert_array_equal(state.obs[:28], state.obs[28:56])  # the stack is refilled


def test_failure_is_flagged_and_reset_clears_it(ring: Track) -> None:
    rig = EmbeddedRig(ring, seed=0, config=CoreConfig(n_opponents=0, max_episode_steps=None))
    for _ in range(600):  # full throttle, wheel turned: off the track within seconds
        rig.apply([1.0, 1.0, -1.0])
        if rig.observe().failure:
            break
    state = rig.observe()
    assert state.failure and state.out_of_track and state.margin < 0.0
    assert np.isinf(state.opponent_distance)
    assert not rig.reset().failure


def test_telemetry_is_a_plain_record_for_a_view(rig: EmbeddedRig) -> None:
    rig.apply([0.0, 1.0, -1.0])
    tel = rig.telemetry()
    assert isinstance(tel, Telemetry)
    state = rig.observe()
    assert tel.seq == state.seq and tel.speed == state.speed and tel.margin == state.margin
    x, y = rig.core.state.x[0], rig.core.state.y[0]
    assert (tel.pose.x, tel.pose.y) == (x, y)
    assert tel.opponent is not None and tel.opponent_speed is not None
    gap = np.hypot(tel.opponent.x - x, tel.opponent.y - y)
    assert gap == pytest.approx(state.obs[index("opponent_distance")] * 100.0, rel=1e-6)
    json.dumps(asdict(tel))  # JSON-ready as it is


def test_close_refuses_further_use(rig: EmbeddedRig) -> None:
    rig.close()
    rig.close()
    with pytest.raises(RuntimeError, match="closed"):
        rig.observe()

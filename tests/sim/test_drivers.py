"""Drivers: expert, overtaking policy, synthetic humans by skill, input conversion."""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.sim.controls import increment_from_absolute
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.drivers import (
    SKILL_PROFILES,
    OvertakingDriver,
    SyntheticDriver,
    follow_speed,
    skill_profile,
)
from hcsf.sim.follower import CarView
from hcsf.sim.track import Track


def test_skill_profiles_grow_worse_as_skill_falls() -> None:
    for worse, better in zip([1, 2, 3, 4], [2, 3, 4, 5], strict=True):
        a, b = SKILL_PROFILES[worse], SKILL_PROFILES[better]
        assert a.reaction_delay > b.reaction_delay
        assert a.steer_noise > b.steer_noise
        assert a.brake_late_mean > b.brake_late_mean
        assert a.speed_scale < b.speed_scale
    with pytest.raises(ValueError, match="1-5"):
        skill_profile(6)


def test_small_improvement_per_session() -> None:
    first, third = skill_profile(2, 0), skill_profile(2, 2)
    assert third.brake_late_mean < first.brake_late_mean
    assert third.brake_late_mean > 0.8 * first.brake_late_mean


def test_inputs_are_absolute_smooth_and_rate_limited(ring: Track) -> None:
    core = BatchedRaceCore(ring, 4, CoreConfig(n_opponents=0), seed=0)
    core.reset()
    driver = SyntheticDriver(core.line, skill=1, n_cars=4, seed=0)
    previous = None
    for _ in range(120):
        u = driver.act(core.view())
        assert u.shape == (4, 3) and np.all(np.abs(u) <= 1.0)
        if previous is not None:
            step = np.abs(u - previous)
            assert np.all(step[:, 0] <= driver.profile.hand_rate / 30 + 1e-9)
            assert np.all(step[:, 1:] <= driver.profile.foot_rate / 30 + 1e-9)
        previous = u
        core.step(increment_from_absolute(u, core.controls[:4]))


def test_seeded_driver_is_deterministic(ring: Track) -> None:
    def run() -> np.ndarray:
        core = BatchedRaceCore(ring, 2, seed=1)
        core.reset()
        driver = SyntheticDriver(core.line, skill=2, n_cars=2, seed=9)
        for _ in range(90):
            core.step(driver.action(core.view(), core.controls[:2]))
        return core.state.x.copy()

    assert np.array_equal(run(), run())


def test_cars_of_one_persona_drive_alike(ring: Track) -> None:
    # Cars 0 and 2 are one person, car 1 another: from the same start, 0 and 2 stay equal.
    core = BatchedRaceCore(ring, 3, CoreConfig(n_opponents=0), seed=1)
    core.reset()
    driver = SyntheticDriver(core.line, skill=1, n_cars=3, seed=4, personas=[0, 1, 0])
    for _ in range(300):
        core.step(driver.action(core.view(), core.controls[:3]))
    assert np.array_equal(core.state.data[:, 0], core.state.data[:, 2])
    assert not np.array_equal(core.state.data[:, 0], core.state.data[:, 1])
    with pytest.raises(ValueError, match="personas must be 3 indices"):
        SyntheticDriver(core.line, skill=1, n_cars=3, personas=[0, 1])


@pytest.mark.slow
def test_low_skill_fails_more_than_high_skill(ring: Track) -> None:
    fails = {}
    for skill in (1, 5):
        core = BatchedRaceCore(ring, 6, CoreConfig(n_opponents=0), seed=0)
        core.reset()
        driver = SyntheticDriver(core.line, skill=skill, n_cars=6, seed=skill)
        count = 0
        for _ in range(30 * 120):
            _, _, term, trunc, info = core.step(driver.action(core.view(), core.controls[:6]))
            count += int(info["failure"].sum())
            done = np.flatnonzero(term | trunc)
            core.reset_envs(done)
            driver.reset(done)
        fails[skill] = count / 6 / 2.0  # per driver per minute
    assert fails[1] >= 1.0  # several failures in five minutes
    assert fails[5] <= 0.2  # rarely


def test_overtaking_policy_passes_the_opponent(ring: Track) -> None:
    cfg = CoreConfig(opponent_start_gap=(60.0, 60.0))
    core = BatchedRaceCore(ring, 1, cfg, seed=0)
    core.reset()
    driver = OvertakingDriver(core.line)
    ahead = False
    for _ in range(30 * 90):
        _, _, _term, _, info = core.step(driver.action(core.view(), core.controls[:1]))
        assert not info["collision"][0]
        view = core.view()
        if view.opp_ds[0] < -20.0:
            ahead = True
            break
    assert ahead


def _numpy_passing_offset(driver: OvertakingDriver, view: CarView) -> tuple[np.ndarray, ...]:
    """The numpy expressions ``kernels.passing_offsets`` replaced (kept here as the reference)."""
    track = driver.line.track
    wl, wr = track.widths_at(view.s)
    margin = driver.line.edge_margin + 0.8
    near = (view.opp_ds > -12.0) & (view.opp_ds < driver.engage)
    ahead = view.s[:, None] + np.array([0.0, 30.0, 60.0])[None, :]
    straight = np.abs(track.curvature_at(ahead)).max(axis=1) < 1.0 / 250.0
    alongside = (view.opp_ds < 8.0) & (view.opp_ds > -12.0)
    committed = alongside & (np.abs(view.n - view.opp_n) > 2.6)
    left = view.opp_n + driver.pass_offset
    right = view.opp_n - driver.pass_offset
    room_left = wl - margin - left
    room_right = right - (-wr + margin)
    side = view.n - view.opp_n
    go_left = np.where(np.abs(side) > 1.0, side > 0.0, room_left >= room_right)
    lane = np.where(go_left, left, right)
    fits = (np.where(go_left, room_left, room_right) >= 0.0) & (straight | committed)
    shift = np.where(near & fits, lane - driver.line.offset_at(view.s), 0.0)
    behind = (view.opp_ds > 0.0) & (view.opp_ds < 150.0) & (np.abs(view.n - view.opp_n) < 2.6)
    room = view.opp_ds - driver.follow_gap - 0.8 * view.speed
    return shift, np.where(behind, follow_speed(view.opp_speed, room, 5.0), np.inf)


def test_passing_offsets_are_the_numpy_expressions_to_the_bit(ring: Track) -> None:
    # 20,000 cars around the lap, near and far from an opponent (and one without: inf gap)
    core = BatchedRaceCore(ring, 1, seed=0)
    driver = OvertakingDriver(core.line, engage=45.0)
    rng = np.random.default_rng(7)
    k = 20_000
    s = rng.uniform(0.0, ring.length, k)
    opp_ds = rng.uniform(-30.0, 200.0, k)
    opp_ds[::97] = np.inf
    fields = {name: np.zeros(k) for name in CarView.__dataclass_fields__}
    fields.update(
        s=s, n=rng.uniform(-8.0, 8.0, k), speed=rng.uniform(0.0, 70.0, k), opp_ds=opp_ds,
        opp_n=rng.uniform(-8.0, 8.0, k), opp_speed=rng.uniform(0.0, 70.0, k),
    )  # fmt: skip
    view = CarView(**fields)
    shift, cap = driver.passing_offset(view)
    want_shift, want_cap = _numpy_passing_offset(driver, view)
    assert (shift != 0.0).sum() > 100 and np.isfinite(cap).sum() > 100  # both rules at work
    np.testing.assert_array_equal(shift, want_shift)
    np.testing.assert_array_equal(cap, want_cap)

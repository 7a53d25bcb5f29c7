"""Input sources: a synthetic driver of a given skill, and a live source a device feeds."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from hcsf.rig import EmbeddedRig, InputSource, LiveInput, StalePolicy, SyntheticInput, human_action
from hcsf.sim.controls import increment_from_absolute
from hcsf.sim.drivers import SyntheticDriver
from hcsf.sim.track import Track


class Clock:
    """A clock the test moves by hand (no sleeping)."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock() -> Clock:
    return Clock()


def test_both_sources_are_input_sources(ring: Track, clock: Clock) -> None:
    rig = EmbeddedRig(ring, seed=0)
    assert isinstance(SyntheticInput.of_skill(rig, 2, seed=0), InputSource)
    assert isinstance(LiveInput(clock=clock), InputSource)


def test_synthetic_input_is_the_synthetic_driver(ring: Track) -> None:
    rig = EmbeddedRig(ring, seed=0)
    source = SyntheticInput.of_skill(rig, 4, session=1, seed=7)
    twin = SyntheticDriver(rig.line, 4, session=1, seed=7)
    for _ in range(90):
        u = source.read()
        assert u.shape == (3,)
        np.testing.assert_array_equal(u, twin.act(rig.car_view())[0])
        state = rig.observe()
        rig.apply(increment_from_absolute(u, state.controls))
    assert rig.observe().speed > 5.0


def test_a_synthetic_driver_drives_the_embedded_rig_through_resets(ring: Track) -> None:
    rig = EmbeddedRig(ring, seed=1)
    source = SyntheticInput.of_skill(rig, 1, seed=3)  # a novice: fails now and then
    start, resets = rig.observe(), 0
    for _ in range(30 * 40):
        state = rig.observe()
        if state.failure or state.stationary:
            resets += 1
            rig.reset()
            source.reset()
            continue
        rig.apply(human_action(source, state))
    assert rig.core.progress[0] > 1000.0  # metres along the lap, resets included
    assert resets >= 1 and resets == rig.core.failures[0]  # every failure was reset
    assert rig.observe().seq == start.seq + 30 * 40


def test_human_action_is_the_one_conversion(ring: Track, clock: Clock) -> None:
    live = LiveInput(clock=clock)
    live.push([0.5, 1.0, -1.0])
    rig = EmbeddedRig(ring, seed=0)
    state = rig.observe()
    np.testing.assert_array_equal(
        human_action(live, state), increment_from_absolute([0.5, 1.0, -1.0], state.controls)
    )


def test_live_input_holds_the_last_push(clock: Clock) -> None:
    live = LiveInput(stale_after=0.25, clock=clock)
    live.push([0.2, 0.6, -1.0])
    for _ in range(5):
        clock.now += 0.05  # 0.25 s in all: still fresh
        np.testing.assert_array_equal(live.read(), [0.2, 0.6, -1.0])
    assert live.stale_reads == 0 and not live.stale
    live.push([2.0, -3.0, 0.5])  # clipped
    np.testing.assert_array_equal(live.read(), [1.0, -1.0, 0.5])


def test_stale_input_is_detected_counted_and_safe(clock: Clock) -> None:
    live = LiveInput(stale_after=0.25, clock=clock)
    np.testing.assert_array_equal(live.read(), [0.0, -1.0, -1.0])  # nothing pushed yet
    assert live.stale_reads == 1 and live.stale_spells == 1
    live.push([-0.3, 0.9, 0.4])
    clock.now += 0.3
    assert live.stale
    for _ in range(3):  # hold the wheel and the brake, release the throttle
        np.testing.assert_array_equal(live.read(), [-0.3, -1.0, 0.4])
    assert live.stale_reads == 4 and live.stale_spells == 2
    live.push([-0.2, 0.8, -1.0])
    np.testing.assert_array_equal(live.read(), [-0.2, 0.8, -1.0])
    clock.now += 1.0
    live.read()
    assert live.stale_spells == 3 and live.stale_reads == 5


def test_stale_policy_is_configurable(clock: Clock) -> None:
    policy = StalePolicy(hold_steer=False, release_throttle=True, hold_brake=False)
    live = LiveInput(stale_after=0.1, clock=clock, policy=policy)
    live.push([0.7, 1.0, 1.0])
    clock.now += 0.2
    np.testing.assert_array_equal(live.read(), [0.0, -1.0, -1.0])


def test_bad_pushes_are_refused_and_change_nothing(clock: Clock) -> None:
    live = LiveInput(clock=clock)
    live.push([0.1, 0.2, -1.0])
    for bad in ([np.nan, 0.0, 0.0], [0.0, 1.0], [[0.0, 0.0, 0.0]], [0.0, np.inf, 0.0]):
        with pytest.raises(ValueError, match="3 finite numbers"):
            live.push(bad)
    assert live.rejected == 4 and live.pushes == 1
    np.testing.assert_array_equal(live.read(), [0.1, 0.2, -1.0])
    with pytest.raises(ValueError, match="stale_after"):
        LiveInput(stale_after=0.0)


def test_pushes_from_another_thread_are_whole(clock: Clock) -> None:
    live = LiveInput(clock=clock)
    values = [np.full(3, v) for v in np.linspace(-1.0, 1.0, 2001)]

    def device() -> None:
        for v in values:
            live.push(v)

    thread = threading.Thread(target=device)
    thread.start()
    reads = [live.read() for _ in range(2000)]
    thread.join()
    for u in reads:  # never a mix of two pushes (the clock stands still: never stale)
        assert u[0] == u[1] == u[2] or np.array_equal(u, [0.0, -1.0, -1.0])
    assert live.pushes == len(values)
    np.testing.assert_array_equal(live.read(), [1.0, 1.0, 1.0])

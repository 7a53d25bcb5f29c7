"""The one conversion between absolute wheel/pedal inputs and action increments."""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.sim.controls import (
    NEUTRAL,
    RATE,
    absolute_from_increment,
    apply_increment,
    check_action,
    increment_from_absolute,
)


def test_rates_follow_the_rig() -> None:
    # 900 deg/s of wheel over a 320 deg half lock; pedals 12 /s; at 30 Hz.
    assert pytest.approx([900 / 320 / 30, 0.4, 0.4]) == RATE / 30.0


def test_round_trip_within_the_rate_limit() -> None:
    rng = np.random.default_rng(1)
    controls = rng.uniform(-1, 1, (200, 3))
    target = np.clip(controls + rng.uniform(-0.09, 0.09, (200, 3)), -1, 1)
    action = increment_from_absolute(target, controls)
    assert np.all(np.abs(action) <= 1.0)
    assert np.allclose(absolute_from_increment(action, controls), target)


def test_far_targets_are_approached_at_the_rate_limit() -> None:
    action = increment_from_absolute([1.0, 1.0, -1.0], NEUTRAL)
    assert action == pytest.approx([1.0, 1.0, 0.0])
    after = absolute_from_increment(action, NEUTRAL)
    assert after == pytest.approx([RATE[0] / 30, -0.6, -1.0])


def test_actions_are_clipped_and_nan_refused() -> None:
    assert check_action([[3.0, -7.0, 0.5]], 1).tolist() == [[1.0, -1.0, 0.5]]
    with pytest.raises(ValueError, match="NaN"):
        check_action([[np.nan, 0.0, 0.0]], 1)
    with pytest.raises(ValueError, match="shape"):
        check_action(np.zeros((2, 2)), 2)
    # Controls never leave [-1, 1].
    assert apply_increment(np.array([0.99, 1.0, -1.0]), np.array([1.0, 1.0, -1.0])).tolist() == [
        1.0,
        1.0,
        -1.0,
    ]

"""How failures begin: over speed or a falling margin held for a second (built up), or a
last-second steering jump (a slip)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hcsf.sim.track_io import default_circuit
from hcsf.study.failure_onsets import ONSET_COLUMNS, allowed_speed, failure_onsets, onset_summary
from hcsf.study.simulated_drive import DriveRecord

TICKS = 90  # 3 s at 30 Hz


@pytest.fixture(scope="module")
def ring():
    return default_circuit()


@pytest.fixture(scope="module")
def limit(ring) -> np.ndarray:
    return allowed_speed(ring)


def _car(ring, limit, code: str, speed_share: float, margin: np.ndarray, steer: np.ndarray):
    """A car along the centre line through the slowest corner at a share of its allowed speed."""
    s0 = float(ring.s[int(np.argmin(limit))]) - 40.0
    s = s0 + np.linspace(0.0, 40.0, TICKS)
    x, y = ring.to_xy(s, np.zeros(TICKS))
    return pd.DataFrame({
        "participant": code, "t": np.arange(TICKS) / 30.0, "x": x, "y": y,
        "speed": speed_share * ring.sample(limit, s), "margin": margin, "human_steer": steer,
    })  # fmt: skip


def test_allowed_speed_is_the_line_at_full_grip(ring, limit) -> None:
    assert limit.shape == ring.s.shape
    assert 5.0 < limit.min() < limit.max() < 100.0


def test_a_hot_corner_is_built_up_and_a_slip_is_not(ring, limit) -> None:
    steady = np.full(TICKS, 2.0)
    dropping = steady.copy()
    dropping[-6:] = np.linspace(1.5, 0.1, 6)  # the margin falls only in its last 0.2 s
    jump = np.zeros(TICKS)
    jump[80] = 0.9  # a steering increment of 0.9 a third of a second before the failure
    steps = pd.concat([
        _car(ring, limit, "hot", 1.2, steady, np.zeros(TICKS)),
        _car(ring, limit, "slip", 0.5, dropping, jump),
    ])  # fmt: skip
    events = pd.DataFrame({
        "participant": ["hot", "hot", "slip"], "session": 2, "t": [1.0, 3.0, 3.0],
        "kind": ["reset", "out_of_track", "out_of_track"], "value": np.nan,
    })  # fmt: skip
    onsets = failure_onsets(DriveRecord(steps, events, 3.0), ring, limit)
    assert tuple(onsets.columns) == ONSET_COLUMNS
    hot, slip = onsets.set_index("participant").loc[["hot", "slip"]].itertuples()
    # the look-back stops at the reset at 1 s: 2 s of over speed, then the failure
    assert hot.over_speed_s == pytest.approx(2.0) and hot.rising and not hot.steer_jump
    assert slip.over_speed_s == 0.0 and slip.margin_falling_s < 0.5
    assert not slip.rising and slip.steer_jump
    summary = onset_summary(onsets)
    assert summary == {"failures": 2, "rising": 0.5, "over_speed": 0.5, "margin_falling": 0.0,
                       "steer_jump": 0.5}  # fmt: skip


def test_no_failures_give_no_shares() -> None:
    empty = pd.DataFrame(columns=list(ONSET_COLUMNS))
    summary = onset_summary(empty)
    assert summary["failures"] == 0 and np.isnan(summary["rising"])

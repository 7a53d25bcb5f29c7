"""Opponents: strength, aggression (defending), reaction to the ego car."""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.opponent import OpponentStyle
from hcsf.sim.track import Track


def test_style_validation() -> None:
    assert OpponentStyle().speed_scale == pytest.approx(0.85)
    with pytest.raises(ValueError, match="aggression"):
        OpponentStyle(aggression=1.5)


def opponent_speed_after(ring: Track, strength: float, seconds: float = 40.0) -> float:
    cfg = CoreConfig(opponent_style=OpponentStyle(strength=strength))
    core = BatchedRaceCore(ring, 1, cfg, seed=0)
    core.reset()
    for _ in range(int(30 * seconds)):
        core.step(np.array([[0.0, 0.0, 1.0]]))  # ego stays parked at the start
    return float(core.progress[0]), float(core.s[1])


def test_stronger_opponents_get_further(ring: Track) -> None:
    _, weak = opponent_speed_after(ring, 0.0)
    _, strong = opponent_speed_after(ring, 1.0)
    assert strong > weak + 50.0


def test_opponents_stay_on_track(ring: Track) -> None:
    core = BatchedRaceCore(ring, 2, CoreConfig(n_opponents=3), seed=0)
    core.reset()
    worst = np.inf
    for _ in range(30 * 60):
        core.step(np.tile([0.0, -1.0, 1.0], (2, 1)))
        opp = np.arange(2, core.k)
        worst = min(worst, core.track.edge_distance(core.s[opp], core.n_lat[opp]).min())
    assert worst > 0.0


def test_aggressive_opponent_blocks_the_ego_side(ring: Track) -> None:
    shifts = {}
    for aggression in (0.0, 1.0):
        cfg = CoreConfig(
            opponent_style=OpponentStyle(aggression=aggression), opponent_start_gap=(20.0, 20.0)
        )
        core = BatchedRaceCore(ring, 1, cfg, seed=0)
        core.reset(start_s=200.0)  # on the main straight
        # Put the ego 3 m to the side of its line, as if setting up a pass.
        core.state.y[0] += 3.0 * np.cos(core.state.yaw[0])
        core.state.x[0] -= 3.0 * np.sin(core.state.yaw[0])
        core._project(global_search=True)
        moved = []
        for _ in range(90):  # while the ego is within the opponent's defend range
            core.step(np.array([[0.0, -1.0, 1.0]]))
            moved.append(core.n_lat[1] - core.opp_line.offset_at(core.s[1:2])[0])
        shifts[aggression] = max(moved)
    # The ego sits 3 m to the left of the line: the aggressive opponent moves left.
    assert shifts[1.0] > shifts[0.0] + 0.5

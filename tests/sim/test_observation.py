"""The 133-value observation: layout, stacking, and values that mean what they say."""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.sim import observation as ob
from hcsf.sim.core import BatchedRaceCore
from hcsf.sim.track import Track


def test_layout_matches_the_paper_table() -> None:
    assert ob.OBS_DIM == 133
    assert ob.FRAME_SIZE == 28  # stacked values per step
    assert ob.N_STACK * ob.FRAME_SIZE + 21 == 133
    assert ob.index("speed") == 0 and ob.index("speed[t-1]") == 28
    assert ob.index("ray_0") == 14 and ob.index("ray_10") == 24
    assert ob.index("steer") == 25 and ob.index("brake[t-3]") == 111
    assert ob.index("out_of_track") == 112
    assert ob.index("curvature_ahead_0") == 113 and ob.index("curvature_ahead_11") == 124
    assert ob.index("heading_error") == 125 and ob.index("yaw") == 126
    assert [ob.OBS_NAMES[i] for i in range(127, 133)] == [
        "opponent_distance",
        "opponent_direction",
        "opponent_speed",
        "opponent_heading",
        "opponent_yaw",
        "opponent_brake",
    ]
    assert len(set(ob.OBS_NAMES)) == 133


def test_columns_by_name_are_the_layouts_indices() -> None:
    """The core fills the observation by these names (docs/observation.md), not by position."""
    stacked = ob.N_STACK * ob.FRAME_SIZE
    for columns, offset in ((ob.FRAME_COLUMNS, 0), (ob.CURRENT_COLUMNS, stacked)):
        for name, col in columns.items():
            if isinstance(col, int):
                assert ob.index(name) == offset + col
            else:
                indices = [ob.index(f"{name}_{k}") for k in range(col.stop - col.start)]
                assert indices == list(range(offset + col.start, offset + col.stop))
    assert ob.FRAME_COLUMNS["ray"] == slice(14, 25) and ob.CURRENT_COLUMNS["yaw"] == 14


def test_docs_list_every_index() -> None:
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "observation.md").read_text()
    for i, name in enumerate(ob.OBS_NAMES):
        assert f"| {i} | `{name}` |" in text, name


def test_values_and_stacking(ring: Track) -> None:
    core = BatchedRaceCore(ring, 2, seed=3)
    obs = core.reset()
    phys = ob.physical(obs)
    assert np.all(phys[:, ob.index("speed")] == 0.0)
    assert np.all(phys[:, ob.index("gear")] == 1.0)
    # At the start the car sits on the reference path, heading along it.
    assert np.abs(phys[:, ob.index("gap_to_reference")]).max() < 0.05
    assert np.abs(phys[:, ob.index("heading_error")]).max() < 0.05
    # The side rays reach the edges: left + right = track width at that point.
    width = ring.wl[0] + ring.wr[0]
    rays = phys[:, ob.index("ray_0")] + phys[:, ob.index("ray_10")]
    assert rays == pytest.approx(np.full(2, width), abs=1.5)
    for _ in range(3):
        obs, *_ = core.step(np.tile([0.0, 1.0, -1.0], (2, 1)))
    phys = ob.physical(obs)
    # Each step moves the pedal by the 0.4 rate limit: -1 -> -0.6 -> -0.2 -> 0.2.
    assert phys[0, ob.index("throttle")] == pytest.approx(0.2)
    assert phys[0, ob.index("throttle[t-1]")] == pytest.approx(-0.2)
    assert phys[0, ob.index("throttle[t-2]")] == pytest.approx(-0.6)
    assert phys[0, ob.index("throttle[t-3]")] == pytest.approx(-1.0)
    assert phys[0, ob.index("speed")] > 0 and phys[0, ob.index("speed[t-1]")] < phys[0, 0]
    # One opponent ahead, in front of the car.
    assert 30.0 < phys[0, ob.index("opponent_distance")] < 100.0
    assert abs(phys[0, ob.index("opponent_direction")]) < 0.5


def test_nearest_of_several_opponents(ring: Track) -> None:
    from hcsf.sim.core import CoreConfig

    core = BatchedRaceCore(ring, 1, CoreConfig(n_opponents=3), seed=0)
    obs = core.reset()
    d = np.hypot(core.state.x[1:] - core.state.x[0], core.state.y[1:] - core.state.y[0])
    assert ob.physical(obs)[0, ob.index("opponent_distance")] == pytest.approx(d.min())


def test_no_opponent_reads_far_away(ring: Track) -> None:
    from hcsf.sim.core import CoreConfig

    core = BatchedRaceCore(ring, 1, CoreConfig(n_opponents=0), seed=0)
    phys = ob.physical(core.reset())
    assert phys[0, ob.index("opponent_distance")] == ob.OPPONENT_RANGE
    assert phys[0, ob.index("opponent_speed")] == 0.0

"""The monitor shipped in the package: loads with the right metadata and drives the filters."""

from __future__ import annotations

import numpy as np

from hcsf.safety.filters import make_filter
from hcsf.safety.training.setup import load_default_monitor, packaged_monitor
from hcsf.sim.core import BatchedRaceCore
from hcsf.sim.track_io import default_circuit


def test_shipped_monitor_is_small_and_trained_for_this_setup() -> None:
    assert packaged_monitor().stat().st_size < 5 * 1024 * 1024
    monitor = load_default_monitor()  # checks layout id and hash, dims, car and track
    info = monitor.info
    assert (info.car_id, info.track_id, info.hidden) == ("gt3", "hcsf-ring", (256, 256, 256))
    assert info.training["env_steps"] >= 1_000_000
    assert info.training["config"]["hidden"] == [256, 256, 256]


def test_shipped_monitor_drives_the_hcsf_filter_on_a_real_observation() -> None:
    core = BatchedRaceCore(default_circuit(), 1, seed=0)
    obs = core.reset(seed=0)[0]
    hcsf = make_filter("hcsf", load_default_monitor())
    decision = hcsf.decide_or_fallback(obs, np.array([0.0, 1.0, -1.0]))
    assert decision.fault is None
    assert np.isfinite(decision.u).all() and np.abs(decision.u).max() <= 1.0
    assert np.isfinite(decision.v)

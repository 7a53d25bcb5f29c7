"""Each protocol condition builds the filter it names, with the protocol's parameters."""

from __future__ import annotations

import numpy as np

from hcsf.safety.monitor import MonitorInfo, SafetyMonitor
from hcsf.study.conditions import filter_for, filter_params


def small_monitor() -> SafetyMonitor:
    info = MonitorInfo(obs_layout_id="test", obs_layout_hash="sha256:test", car_id="gt3",
                       track_id="ring", hidden=(16, 16))  # fmt: skip
    return SafetyMonitor.initialised(info, seed=0)


def test_protocol_parameters_reach_the_filters(protocol):
    assert filter_params(protocol.condition("hcsf")) == {"gamma": 0.7, "n_candidates": 2000}
    assert filter_params(protocol.condition("lrsf")) == {"threshold": 0.0}
    assert filter_params(protocol.condition("unassisted")) == {}


def test_every_condition_decides(protocol):
    monitor = small_monitor()
    obs = np.random.default_rng(0).normal(size=133).astype(np.float32)
    u_human = np.array([0.2, 0.5, -1.0], dtype=np.float32)
    for condition in protocol.conditions:
        decision = filter_for(condition, monitor).decide(obs, u_human)
        assert np.all(np.isfinite(decision.u)) and decision.u.shape == (3,)
        if condition.filter == "none":
            assert not decision.intervened and np.array_equal(decision.u, u_human)

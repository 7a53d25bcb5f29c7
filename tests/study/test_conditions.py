"""Each protocol condition builds the filter it names, with the protocol's parameters."""

from __future__ import annotations

from typing import get_args

import numpy as np

from hcsf.protocol import Condition, load_protocol
from hcsf.safety.filters import KINDS, HCSFFilter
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


def test_the_protocols_filter_kinds_are_the_filters_kinds():
    assert set(get_args(Condition.model_fields["filter"].annotation)) == set(KINDS)


def test_a_condition_the_lab_adds_builds_its_filter_from_the_protocol(protocol_dir):
    with (protocol_dir / "protocol.toml").open("a", encoding="utf-8") as f:
        f.write('\n[[conditions]]\ncode = "hcsf_g09"\nlabel = "HCSF (gamma 0.9)"\n'
                'filter = "hcsf"\ngamma = 0.9\ncandidates = 500\n')  # fmt: skip
    protocol = load_protocol(protocol_dir)
    assert protocol.condition_codes == ["hcsf", "lrsf", "unassisted", "hcsf_g09"]
    f = filter_for(protocol.condition("hcsf_g09"), small_monitor())
    assert isinstance(f, HCSFFilter) and (f.params.gamma, f.params.n_candidates) == (0.9, 500)

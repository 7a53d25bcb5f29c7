"""Loading a monitor at run time: the shipped one loads, drives the filters; a bad file is one error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hcsf.safety.filters import make_filter
from hcsf.safety.loading import MonitorLoadError, load_monitor, packaged_monitor
from hcsf.safety.monitor import SafetyMonitor
from hcsf.sim.core import BatchedRaceCore
from hcsf.sim.track_io import default_circuit


def test_shipped_monitor_is_small_and_trained_for_this_setup() -> None:
    assert packaged_monitor().stat().st_size < 5 * 1024 * 1024
    monitor = load_monitor()  # checks layout id and hash, dims, car and track
    info = monitor.info
    assert (info.car_id, info.track_id, info.hidden) == ("gt3", "hcsf-ring", (256, 256, 256))
    assert info.training["env_steps"] >= 1_000_000
    assert info.training["config"]["hidden"] == [256, 256, 256]


def test_shipped_monitor_drives_the_hcsf_filter_on_a_real_observation() -> None:
    core = BatchedRaceCore(default_circuit(), 1, seed=0)
    obs = core.reset(seed=0)[0]
    hcsf = make_filter("hcsf", load_monitor())
    decision = hcsf.decide_or_fallback(obs, np.array([0.0, 1.0, -1.0]))
    assert decision.fault is None
    assert np.isfinite(decision.u).all() and np.abs(decision.u).max() <= 1.0
    assert np.isfinite(decision.v)


def test_a_missing_file_is_one_error_naming_it(tmp_path: Path) -> None:
    with pytest.raises(MonitorLoadError, match=r"missing\.safetensors"):
        load_monitor(tmp_path / "missing.safetensors")


def test_a_monitor_trained_for_another_track_is_refused(tmp_path: Path) -> None:
    shipped = SafetyMonitor.load(packaged_monitor())
    info = shipped.info.__class__(**{**shipped.info.__dict__, "track_id": "silverstone_gp"})
    other = SafetyMonitor(shipped.critic, shipped.policy, info).save(tmp_path / "other.safetensors")
    with pytest.raises(
        MonitorLoadError, match=r"track_id.*silverstone_gp|silverstone_gp.*track_id"
    ):
        load_monitor(other)


@pytest.mark.slow  # a fresh interpreter importing torch
def test_the_run_time_loader_does_not_import_training() -> None:
    """Run-time code loads a monitor without the training package (torch optimisers, SAC)."""
    import subprocess
    import sys

    code = "import sys, hcsf.safety.loading, hcsf.safety.filters; print('hcsf.safety.training' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"

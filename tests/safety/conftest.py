"""Shared monitors for the safety tests: small real networks, built deterministically."""

from __future__ import annotations

import pytest
from hcsf.safety.monitor import MonitorInfo, SafetyMonitor

PAPER_LAYOUT = dict(
    obs_layout_id="paper-133-v1",
    obs_layout_hash="sha256:test-layout",
    car_id="bmw_z4_gt3",
    track_id="silverstone_gp",
)


def make_info(**overrides: object) -> MonitorInfo:
    """A MonitorInfo for the paper's 133/3 layout, with fields overridden as given."""
    values: dict[str, object] = dict(PAPER_LAYOUT, training={"steps": 0, "note": "untrained"})
    values.update(overrides)
    return MonitorInfo(**values)  # type: ignore[arg-type]


@pytest.fixture(scope="session")
def paper_monitor() -> SafetyMonitor:
    """An untrained monitor of the paper's full size (133 inputs, 3x256 hidden)."""
    return SafetyMonitor.initialised(make_info(), seed=0)

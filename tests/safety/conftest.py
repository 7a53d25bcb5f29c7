"""Shared fixtures of the safety tests (the monitors themselves are built in monitors.py)."""

from __future__ import annotations

import pytest

from hcsf.safety.monitor import SafetyMonitor

from .monitors import make_info


@pytest.fixture(scope="session")
def paper_monitor() -> SafetyMonitor:
    """An untrained monitor of the paper's full size (133 inputs, 3x256 hidden)."""
    return SafetyMonitor.initialised(make_info(), seed=0)

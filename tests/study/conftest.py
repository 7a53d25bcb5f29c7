"""Shared fixtures of the study tests: the smoke run's monitor, loaded for the default circuit."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcsf.safety.loading import load_monitor
from hcsf.safety.monitor import SafetyMonitor


@pytest.fixture(scope="session")
def monitor(smoke_monitor: Path, track) -> SafetyMonitor:
    """The tiny monitor of the smoke run (right layout, car and track; little skill)."""
    return load_monitor(smoke_monitor, track)

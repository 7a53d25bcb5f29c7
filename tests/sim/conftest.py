"""Shared fixtures for the simulator tests: real track files and the default circuit."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hcsf.sim.track import Track
from hcsf.sim.track_io import default_circuit, load_track

REPO_ROOT = Path(__file__).resolve().parents[2]
TRACKS = Path(os.environ.get("HCSF_SHARED_DIR", REPO_ROOT.parent / "shared")) / "tracks"


@pytest.fixture(scope="session")
def tracks_dir() -> Path:
    """Folder of the shared real track files."""
    return TRACKS


@pytest.fixture(scope="session")
def ring() -> Track:
    """The default circuit, loaded once."""
    return default_circuit()


@pytest.fixture(scope="session")
def silverstone_tumftm() -> Track:
    """TUMFTM Silverstone with its racing-line file."""
    return load_track(
        TRACKS / "tumftm_silverstone.csv", reference=TRACKS / "tumftm_silverstone_raceline.csv"
    )


@pytest.fixture(scope="session")
def silverstone_ac() -> Track:
    """The assetto_corsa_gym Silverstone GP file (borders and racing line)."""
    return load_track(TRACKS / "ac_ks_silverstone-gp.csv")

"""Fixtures for the simulator tests: the default circuit, written out in each track format,
and the real external track files (skipped, naming the path, where a clone has none)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hcsf.sim.raceline import compute_racing_line
from hcsf.sim.track import Track
from hcsf.sim.track_io import default_circuit, load_track, write_ac, write_line, write_tumftm
from hcsf.sim.vehicle import GT3
from tests.shared_files import shared_file


@pytest.fixture(scope="session")
def ring() -> Track:
    """The default circuit, loaded once."""
    return default_circuit()


@pytest.fixture(scope="session")
def ring_line(ring: Track) -> np.ndarray:
    """The GT3 racing line of the default circuit, points (N, 2)."""
    line = compute_racing_line(ring, GT3)
    return np.column_stack([line.x, line.y])


@pytest.fixture(scope="session")
def ring_files(
    tmp_path_factory: pytest.TempPathFactory, ring: Track, ring_line: np.ndarray
) -> dict[str, Path]:
    """The default circuit written by the project in both formats, each with a racing-line file.

    Keys: ``tumftm``, ``tumftm_line`` (``x_m,y_m``), ``ac`` (borders and racing line) and
    ``ac_line`` (``pos_x,pos_y``).
    """
    folder = tmp_path_factory.mktemp("tracks")
    return {
        "tumftm": write_tumftm(ring, folder / "tumftm_hcsf_ring.csv"),
        "tumftm_line": write_line(ring_line, folder / "tumftm_hcsf_ring_raceline.csv"),
        "ac": write_ac(ring, folder / "ac_hcsf_ring.csv", ring_line),
        "ac_line": write_line(
            ring_line, folder / "ac_hcsf_ring-racing_line.csv", ("pos_x", "pos_y")
        ),
    }


@pytest.fixture(scope="session")
def ring_ac(ring_files: dict[str, Path]) -> Track:
    """The default circuit read back from its assetto_corsa_gym file."""
    return load_track(ring_files["ac"])


@pytest.fixture(scope="session")
def tracks_dir() -> Path:
    """Folder of the real external track files (skips when absent)."""
    return shared_file("tracks")


@pytest.fixture(scope="session")
def silverstone_tumftm(tracks_dir: Path) -> Track:
    """TUMFTM Silverstone with its racing-line file."""
    return load_track(
        tracks_dir / "tumftm_silverstone.csv",
        reference=tracks_dir / "tumftm_silverstone_raceline.csv",
    )


@pytest.fixture(scope="session")
def silverstone_ac(tracks_dir: Path) -> Track:
    """The assetto_corsa_gym Silverstone GP file (borders and racing line)."""
    return load_track(tracks_dir / "ac_ks_silverstone-gp.csv")

"""Pilot exports for the power tests: small synthetic studies written in the export format."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcsf_analysis.synthetic import SyntheticConfig, synthetic_study, write_export

SMALL = {"hcsf": 4, "lrsf": 4, "unassisted": 4}


def small_pilot(folder: Path, sizes: dict[str, int] = SMALL, seed: int = 1) -> Path:
    """A short synthetic pilot (every file, steps included) of ``sizes`` participants."""
    cfg = SyntheticConfig(sizes=dict(sizes), minutes=(0.5, 1.0, 0.5), lap_m=300.0, seed=seed)
    return write_export(synthetic_study(cfg), folder)


@pytest.fixture(scope="session")
def pilot_export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One small pilot export, shared (read only) by the tests of this folder."""
    return small_pilot(tmp_path_factory.mktemp("pilot") / "export")

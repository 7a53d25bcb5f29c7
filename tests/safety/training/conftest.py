"""Shared fixtures: one smoke training run through the real CLI, reused by several tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcsf.safety.training.config import packaged_config


@pytest.fixture(scope="session")
def smoke_config() -> Path:
    """The shipped smoke configuration."""
    return packaged_config("smoke")


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory: pytest.TempPathFactory, smoke_config: Path) -> Path:
    """Output folder of `hcsf train --config <smoke> --out DIR` (run once per session)."""
    from hcsf.cli import main

    out = tmp_path_factory.mktemp("smoke") / "run"
    assert main(["train", "--config", str(smoke_config), "--out", str(out)]) == 0
    return out

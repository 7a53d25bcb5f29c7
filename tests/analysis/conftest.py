"""Fixtures shared by the analysis tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from .exports import write_export


@pytest.fixture
def tiny_export(tmp_path: Path) -> Path:
    return write_export(tmp_path / "export")

"""The real external files (the paper, real track files) that live outside the repository.

They are in HCSF_SHARED_DIR, else in shared/ beside the clone. A lab's clone has neither:
a test that needs one of these files asks `shared_file`, which skips it naming the path.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DIR = Path(os.environ.get("HCSF_SHARED_DIR") or REPO_ROOT.parent / "shared")


def shared_file(relative: str) -> Path:
    """SHARED_DIR / relative, or skip the calling test when it is not there."""
    path = SHARED_DIR / relative
    if not path.exists():
        pytest.skip(f"{path} not found: real external files, in HCSF_SHARED_DIR or ../shared")
    return path

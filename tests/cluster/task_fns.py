"""Task functions for the Ray tests, importable by name on the cluster's workers (the fixture
puts the repository root on their path) and run by the drivers in drivers.py."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np


def seeded_sum(item: tuple[int, int]) -> float:
    """A seeded draw: the same (index, seed) gives the same value on any process or node."""
    index, seed = item
    return float(np.random.default_rng([seed, index]).normal(size=1000).sum())


def logged_slow(item: tuple[int, str]) -> int:
    """Log this attempt (item, pid) to a file, work a second, log the end, return item²."""
    index, log = item
    with Path(log).open("a") as f:
        f.write(f"start {index} {os.getpid()}\n")
    time.sleep(1.0)
    with Path(log).open("a") as f:
        f.write(f"end {index} {os.getpid()}\n")
    return index * index


def fails_on_three(index: int) -> int:
    """index, or a ValueError for item 3: an error of the work itself, not of a worker."""
    if index == 3:
        raise ValueError("item 3 is bad")
    return index

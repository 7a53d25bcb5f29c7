"""Waiting in tests: on a condition, with a deadline, never a bare sleep that hopes."""

from __future__ import annotations

import time
from collections.abc import Callable

POLL_S = 0.01
"""How often a condition without an event of its own is looked at again."""


def wait_until(predicate: Callable[[], bool], timeout: float = 30.0, what: str = "") -> None:
    """Return as soon as ``predicate()`` holds; fail naming ``what`` after ``timeout`` seconds.

    Example: ``wait_until(lambda: frames.latest() is not None, 10, "the first frame")``.
    """
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what or predicate}")
        time.sleep(POLL_S)

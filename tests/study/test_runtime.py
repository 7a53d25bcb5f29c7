"""The process-wide settings of a control loop: BLAS threads, and the collector frozen while it runs."""

from __future__ import annotations

import gc

import pytest
from threadpoolctl import threadpool_info

from hcsf.study.runtime import collector_frozen, configure_process


def test_configure_process_limits_blas_and_refuses_zero_threads():
    configure_process()
    blas = [p for p in threadpool_info() if p["user_api"] == "blas"]
    assert blas and all(p["num_threads"] == 1 for p in blas)
    with pytest.raises(ValueError, match="blas_threads"):
        configure_process(0)


class Cycle:
    """An object in a reference cycle: only the collector frees it."""

    def __init__(self) -> None:
        self.me = self


def test_collector_frozen_collects_first_freezes_the_heap_and_gives_it_back():
    gc.unfreeze()
    leftover = Cycle()
    del leftover  # garbage from before the loop: collected, not frozen for good
    with collector_frozen():
        assert gc.get_freeze_count() > 1000  # the modules, numpy, the store: out of reach
        assert not any(isinstance(o, Cycle) for o in gc.get_objects())
        during = Cycle()
        del during
        assert gc.collect() >= 1  # what the loop itself leaves is still collected
    assert gc.get_freeze_count() == 0


def test_collector_frozen_unfreezes_when_the_loop_raises():
    gc.unfreeze()
    with pytest.raises(RuntimeError), collector_frozen():
        raise RuntimeError("the loop failed")
    assert gc.get_freeze_count() == 0

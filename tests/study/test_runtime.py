"""The run time of a control loop, in one module: BLAS threads, the heap frozen while it runs
(holds that nest), and real-time scheduling for the calling thread where the OS allows it."""

from __future__ import annotations

import gc
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from threadpoolctl import threadpool_info

import hcsf
from hcsf.study.runtime import (
    configure_process,
    heap_freeze_holds,
    heap_frozen,
    realtime_scheduling,
    this_thread_realtime,
)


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


def test_heap_frozen_collects_first_freezes_the_heap_and_gives_it_back():
    gc.unfreeze()
    leftover = Cycle()
    del leftover  # garbage from before the loop: collected, not frozen for good
    with heap_frozen(collect_first=True):
        assert gc.get_freeze_count() > 1000  # the modules, numpy, the store: out of reach
        assert not any(isinstance(o, Cycle) for o in gc.get_objects())
        during = Cycle()
        del during
        assert gc.collect() >= 1  # what the loop itself leaves is still collected
    assert gc.get_freeze_count() == 0


def test_heap_frozen_unfreezes_when_the_loop_raises():
    gc.unfreeze()
    with pytest.raises(RuntimeError), heap_frozen(collect_first=True):
        raise RuntimeError("the loop failed")
    assert gc.get_freeze_count() == 0 and heap_freeze_holds() == 0


def test_heap_frozen_nests_and_only_the_last_release_unfreezes():
    """The live host holds the freeze for a session, the runner again around its loop: the
    runner's end leaves the server's heap frozen, the host's end gives it back, once."""
    gc.unfreeze()
    outer = heap_frozen()
    with heap_frozen(collect_first=True):
        assert heap_freeze_holds() == 2
    assert gc.get_freeze_count() > 1000 and heap_freeze_holds() == 1  # still frozen
    outer.release()
    outer.release()  # a second release of the same hold changes nothing
    assert gc.get_freeze_count() == 0 and heap_freeze_holds() == 0


def test_a_hold_taken_by_one_thread_is_released_by_another():
    gc.unfreeze()
    hold = heap_frozen()
    worker = threading.Thread(target=hold.release)
    worker.start()
    worker.join(10)
    assert not worker.is_alive() and gc.get_freeze_count() == 0


def _realtime_granted() -> bool:
    """Whether this OS lets this process (root, CAP_SYS_NICE) run a thread real-time."""
    if not hasattr(os, "sched_setscheduler") or os.geteuid() != 0:
        return False
    with realtime_scheduling() as granted:
        return granted


needs_linux_root = pytest.mark.skipif(
    not _realtime_granted(),
    reason="real-time scheduling needs root with CAP_SYS_NICE on Linux (a container may drop it)",
)


@needs_linux_root
def test_realtime_scheduling_runs_the_block_under_fifo_and_gives_the_old_policy_back():
    before = os.sched_getscheduler(0)
    with realtime_scheduling(priority=7) as granted:
        assert granted
        assert os.sched_getscheduler(0) == os.SCHED_FIFO
        assert os.sched_getparam(0).sched_priority == 7
    assert os.sched_getscheduler(0) == before


@needs_linux_root
def test_realtime_scheduling_without_the_right_runs_the_block_as_it_was():
    # an ordinary user without an rtprio limit (nobody), in a process of its own
    code = (
        "import os\n"
        "from hcsf.study.runtime import realtime_scheduling\n"
        "os.setgid(65534); os.setuid(65534)\n"
        "with realtime_scheduling() as granted:\n"
        "    print(granted, os.sched_getscheduler(0) == os.SCHED_OTHER)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(hcsf.__file__).parents[1])}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    assert out.stdout.split() == ["False", "True"]


@needs_linux_root
def test_a_grant_is_given_back_only_by_its_own_thread():
    grant = this_thread_realtime(6)
    assert grant is not None and os.sched_getscheduler(0) == os.SCHED_FIFO
    failed: list[BaseException] = []

    def other() -> None:
        try:
            grant.restore()
        except RuntimeError as exc:
            failed.append(exc)

    thread = threading.Thread(target=other)
    thread.start()
    thread.join(10)
    assert "given back by the thread it was granted to" in str(failed[0])
    assert os.sched_getscheduler(0) == os.SCHED_FIFO  # untouched by the other thread
    grant.restore()
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_realtime_scheduling_refuses_a_priority_outside_1_to_99():
    with pytest.raises(ValueError, match=r"1\.\.99"), realtime_scheduling(priority=0):
        pass

"""Process-wide settings a control loop needs, set once by whoever runs the loop (not by filters).

The filters' matrices are small (a few hundred rows): numpy's BLAS is fastest on one thread
for them (docs/benchmarks.md, "Safety filters"), and a multi-threaded BLAS would also compete
with the writer thread and the simulator for the lab PC's cores. Building a filter changes
nothing process-wide; the session runner, the simulated drives and the filter evaluation
call ``configure_process`` instead.

A live loop also keeps the garbage collector's full collections out of its ticks
(``collector_frozen``): everything built before the loop starts (the modules, the monitor,
the track, the store) is moved out of the collector's reach, so a collection during the
session scans only what the session itself allocated (milliseconds at most, instead of a
pause of the whole heap).

And a live loop asks the OS to run its thread under real-time scheduling
(``realtime_scheduling``) where the OS allows it: on a busy PC (a browser drawing WebGL in
software takes both cores of the development VM) an ordinary thread that sleeps to its next
tick wakes up to tens of milliseconds late, a real-time one within a fraction of a
millisecond (docs/benchmarks.md, "Drive view"). The web app does the same for its
event-loop thread while a live session runs (``RELAY_PRIORITY``): the loop needs the
interpreter lock, and an ordinary thread preempted while it holds the lock keeps the loop
waiting. Where it is not allowed, the loop runs as before.
"""

from __future__ import annotations

import gc
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from threadpoolctl import threadpool_limits

BLAS_THREADS = 1
"""numpy's BLAS threads while a control loop runs."""

REALTIME_PRIORITY = 10
"""The loop thread's SCHED_FIFO priority (1-99): above every ordinary thread, below the
kernel's own real-time threads (50 and up)."""

RELAY_PRIORITY = 5
"""The web server's event-loop thread's priority while a live session runs: it relays the
drive view's input to the loop, and the loop needs the interpreter lock it holds, so it must
not be preempted by ordinary threads either (below the loop's own priority)."""


def configure_process(blas_threads: int | None = BLAS_THREADS) -> None:
    """Limit numpy's BLAS to ``blas_threads`` threads for the rest of the process (None: leave)."""
    if blas_threads is not None:
        if blas_threads < 1:
            raise ValueError(f"blas_threads must be >= 1, got {blas_threads}")
        threadpool_limits(blas_threads, user_api="blas")


@contextmanager
def collector_frozen() -> Iterator[None]:
    """Collect once, then freeze every object that exists (``gc.freeze``) until the block ends.

    For a wall-clock loop: a full collection scanning the whole heap (every imported module,
    the monitor's networks, the store's metadata) can take tens of milliseconds, a late
    tick; frozen objects are never scanned. The garbage collected first is what a freeze
    would otherwise keep for good; ``gc.unfreeze`` at the end returns everything to the
    collector, so a long-lived process (the web app) loses nothing between sessions.
    """
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


@contextmanager
def realtime_scheduling(priority: int = REALTIME_PRIORITY, tid: int = 0) -> Iterator[bool]:
    """Run thread ``tid`` (0: the calling one) under SCHED_FIFO at ``priority`` for the block,
    where the OS allows it; yields whether it was granted.

    Linux grants it to root, to a process with CAP_SYS_NICE, or to a user whose ``rtprio``
    limit (``ulimit -r``, /etc/security/limits.conf) reaches ``priority``; elsewhere (another
    OS, no permission) the block runs unchanged. At the end the thread's policy comes back,
    and so does that of every thread started meanwhile that inherited the real-time policy
    (a new thread takes its creator's): nothing stays real-time after the block. The kernel's
    real-time throttling (95% of each second by default) keeps a runaway loop from freezing
    the PC.
    """
    if not 1 <= priority <= 99:
        raise ValueError(f"priority must be 1..99, got {priority}")
    if not hasattr(os, "sched_setscheduler"):
        yield False
        return
    already = _realtime_threads()
    policy, param = os.sched_getscheduler(tid), os.sched_getparam(tid)
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
    except OSError:  # PermissionError without the right, EINVAL in some containers
        yield False
        return
    try:
        yield True
    finally:
        with suppress(OSError):  # the thread may have ended
            os.sched_setscheduler(tid, policy, param)
        target = tid or threading.get_native_id()
        for other in _realtime_threads() - already - {target}:
            with suppress(OSError):
                os.sched_setscheduler(other, os.SCHED_OTHER, os.sched_param(0))


def _realtime_threads() -> set[int]:
    """This process's threads now under a real-time policy (Linux: /proc/self/task)."""
    out = set()
    for entry in Path("/proc/self/task").glob("*"):
        with suppress(OSError, ValueError):
            if os.sched_getscheduler(int(entry.name)) in (os.SCHED_FIFO, os.SCHED_RR):
                out.add(int(entry.name))
    return out

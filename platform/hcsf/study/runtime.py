"""The run time of a control loop, in one place: BLAS threads, the frozen heap and real-time
scheduling. Whoever runs a loop calls it (the session runner, the web app's live host, the
simulated drives and the filter evaluation), never a filter.

The filters' matrices are small (a few hundred rows): numpy's BLAS is fastest on one thread
for them (docs/benchmarks.md, "Safety filters"), and a multi-threaded BLAS would also compete
with the writer thread and the simulator for the lab PC's cores. Building a filter changes
nothing process-wide; the loops call ``configure_process`` instead.

A live loop keeps the garbage collector's full collections out of its ticks
(``heap_frozen``): everything built before the loop starts (the modules, the monitor, the
track, the store) is moved out of the collector's reach, so a collection during the session
scans only what the session itself allocated (milliseconds at most, instead of a pause of the
whole heap). The freeze is re-entrant: the web app's live host holds it from a session's
start (so the runner's one collection never scans the server's long-lived heap) and the
runner holds it again around its loop; the heap goes back to the collector once, when the last
hold is released.

And a live loop asks the OS to run its thread under real-time scheduling
(``realtime_scheduling``, ``this_thread_realtime``) where the OS allows it: on a busy PC (a
browser drawing WebGL in software takes both cores of the development VM) an ordinary thread
that sleeps to its next tick wakes up to tens of milliseconds late, a real-time one within a
fraction of a millisecond (docs/benchmarks.md, "Drive view"). The web app does the same for
its event-loop thread while a live session runs (``RELAY_PRIORITY``), asked on that thread
itself: the loop needs the interpreter lock, and an ordinary thread preempted while it holds
the lock keeps the loop waiting. A thread only ever puts itself under a real-time policy.
Where it is not allowed, the loop runs as before.
"""

from __future__ import annotations

import gc
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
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


class HeapFreeze:
    """One hold on the frozen heap (``heap_frozen``); ``release`` gives it up, once."""

    def __init__(self, collect_first: bool) -> None:
        global _holds
        with _FREEZE_LOCK:
            if collect_first:
                gc.collect()
            gc.freeze()
            _holds += 1
        self._released = False

    def release(self) -> None:
        """Give this hold up; the last one to go hands the heap back (``gc.unfreeze``)."""
        global _holds
        with _FREEZE_LOCK:
            if self._released:
                return
            self._released = True
            _holds -= 1
            if _holds == 0:
                gc.unfreeze()

    def __enter__(self) -> HeapFreeze:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


_FREEZE_LOCK = threading.RLock()  # re-entrant: a collection may run finalizers that freeze
_holds = 0
"""How many holds on the frozen heap are not released yet (``HeapFreeze``)."""


def heap_frozen(collect_first: bool = False) -> HeapFreeze:
    """Freeze every object that exists now (``gc.freeze``), first collecting if asked, and hold
    the freeze until the returned hold is released (or its ``with`` block ends).

    For a wall-clock loop: a full collection scanning the whole heap (every imported module,
    the monitor's networks, the store's metadata) can take tens of milliseconds, a late tick;
    frozen objects are never scanned. The garbage collected first is what a freeze would
    otherwise keep until the end. Holds nest: each one freezes what exists when it is taken,
    and only the release of the last one returns everything to the collector
    (``gc.unfreeze``), so a long-lived process (the web app) loses nothing between sessions
    and no hold is unfrozen under another's feet. A hold may be released by another thread
    than the one that took it (the live host takes one when it starts a session, its session
    thread releases it).
    """
    return HeapFreeze(collect_first)


def heap_freeze_holds() -> int:
    """How many holds on the frozen heap are taken and not released (0: nothing frozen here)."""
    return _holds


@dataclass(frozen=True)
class RealtimeGrant:
    """The calling thread's real-time policy, granted, and what to give back at the end."""

    thread: int
    policy: int
    param: os.sched_param
    already: frozenset[int]
    """The process's threads that were real-time before (left as they are at the end)."""

    def restore(self) -> None:
        """Give the thread its old policy back, on that thread, and reset every thread started
        meanwhile that inherited the real-time policy (a new thread takes its creator's)."""
        if threading.get_native_id() != self.thread:
            raise RuntimeError("a real-time grant is given back by the thread it was granted to")
        with suppress(OSError):
            os.sched_setscheduler(0, self.policy, self.param)
        for other in _realtime_threads() - self.already - {self.thread}:
            with suppress(OSError):  # the thread may have ended
                os.sched_setscheduler(other, os.SCHED_OTHER, os.sched_param(0))


def this_thread_realtime(priority: int = REALTIME_PRIORITY) -> RealtimeGrant | None:
    """Put the calling thread under SCHED_FIFO at ``priority`` where the OS allows it; the
    grant (None: not granted) is given back with ``RealtimeGrant.restore`` on the same thread.

    Linux grants it to root, to a process with CAP_SYS_NICE, or to a user whose ``rtprio``
    limit (``ulimit -r``, /etc/security/limits.conf) reaches ``priority``; elsewhere (another
    OS, no permission) nothing changes. The kernel's real-time throttling (95% of each second
    by default) keeps a runaway loop from freezing the PC.
    """
    if not 1 <= priority <= 99:
        raise ValueError(f"priority must be 1..99, got {priority}")
    if not hasattr(os, "sched_setscheduler"):
        return None
    already = frozenset(_realtime_threads())
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError:  # PermissionError without the right, EINVAL in some containers
        return None
    return RealtimeGrant(threading.get_native_id(), policy, param, already)


@contextmanager
def realtime_scheduling(priority: int = REALTIME_PRIORITY) -> Iterator[bool]:
    """Run the calling thread under SCHED_FIFO at ``priority`` for the block, where the OS
    allows it (``this_thread_realtime``); yields whether it was granted. At the end the
    thread's policy comes back, and nothing started meanwhile stays real-time."""
    grant = this_thread_realtime(priority)
    try:
        yield grant is not None
    finally:
        if grant is not None:
            grant.restore()


def _realtime_threads() -> set[int]:
    """This process's threads now under a real-time policy (Linux: /proc/self/task)."""
    out = set()
    for entry in Path("/proc/self/task").glob("*"):
        with suppress(OSError, ValueError):
            if os.sched_getscheduler(int(entry.name)) in (os.SCHED_FIFO, os.SCHED_RR):
                out.add(int(entry.name))
    return out

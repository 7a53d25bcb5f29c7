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
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager

from threadpoolctl import threadpool_limits

BLAS_THREADS = 1
"""numpy's BLAS threads while a control loop runs."""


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

"""Process-wide settings a control loop needs, set once by whoever runs the loop (not by filters).

The filters' matrices are small (a few hundred rows): numpy's BLAS is fastest on one thread
for them (docs/benchmarks.md, "Safety filters"), and a multi-threaded BLAS would also compete
with the writer thread and the simulator for the lab PC's cores. Building a filter changes
nothing process-wide; the session runner, the simulated drives and the filter evaluation
call ``configure_process`` instead.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits

BLAS_THREADS = 1
"""numpy's BLAS threads while a control loop runs."""


def configure_process(blas_threads: int | None = BLAS_THREADS) -> None:
    """Limit numpy's BLAS to ``blas_threads`` threads for the rest of the process (None: leave)."""
    if blas_threads is not None:
        if blas_threads < 1:
            raise ValueError(f"blas_threads must be >= 1, got {blas_threads}")
        threadpool_limits(blas_threads, user_api="blas")

"""Independent, seeded tasks mapped over local processes (or a Ray cluster): one interface.

Every caller that runs many independent pieces of work (simulated studies, power studies,
filter-evaluation seeds) hands `map_tasks` a top-level function and its inputs. Each input
carries its own seed, so the results are the same whichever way they are run.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import TypeVar

from hcsf.errors import HcsfError

T = TypeVar("T")
R = TypeVar("R")


class TasksError(HcsfError):
    """Tasks cannot be run as asked (bad worker count, no cluster at that address)."""


def worker_count(workers: int | None, n_items: int) -> int:
    """How many local processes to use: one per core by default, never more than items."""
    count = (os.cpu_count() or 1) if workers is None else workers
    if count < 1:
        raise TasksError(f"--workers must be at least 1, got {count}")
    return max(1, min(count, n_items))


def map_tasks(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    workers: int | None = None,
    ray_address: str | None = None,
) -> list[R]:
    """`[fn(item) for item in items]`, in order, run on local processes or on Ray.

    ``fn`` must be importable by name (a module-level function) and its items picklable.
    ``workers=1`` runs in this process; more uses spawned processes (no fork of a process
    holding threads or torch). ``ray_address`` runs the items as Ray tasks instead.
    """
    if ray_address is not None:
        return _map_on_ray(fn, items, ray_address)
    count = worker_count(workers, len(items))
    if count == 1 or len(items) <= 1:
        return [fn(item) for item in items]
    chunk = max(1, len(items) // (count * 4))
    with ProcessPoolExecutor(count, get_context("spawn")) as pool:
        return list(pool.map(fn, items, chunksize=chunk))


def _map_on_ray(fn: Callable[[T], R], items: Sequence[T], address: str) -> list[R]:
    """Run the items as Ray tasks on the cluster at ``address`` (issue 31: being built)."""
    raise TasksError(f"--ray {address}: running tasks on Ray is not available in this build")

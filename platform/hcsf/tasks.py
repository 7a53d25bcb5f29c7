"""Independent, seeded tasks mapped over local processes (or a Ray cluster): one interface.

Every caller that runs many independent pieces of work (simulated studies, power studies,
filter-evaluation seeds) hands `map_tasks` a top-level function and its inputs. Each input
carries its own seed, so the results are the same whichever way they are run.
"""

from __future__ import annotations

import os
import socket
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


RAY_RETRIES = 3
"""How many times Ray re-runs a task whose worker process or node died (`max_retries`)."""
CONNECT_SECONDS = 5.0
"""How long to wait for the cluster's address to answer before refusing (no work started)."""


def ray_address_of(option: str | None) -> str | None:
    """The cluster to run on: ``--ray ADDRESS``, else ``RAY_ADDRESS``, else none (local)."""
    address = option if option is not None else os.environ.get("RAY_ADDRESS")
    if address is not None and not address.strip():
        raise TasksError("--ray: the cluster address is empty (host:port of the head node)")
    return address.strip() if address is not None else None


def host_port(address: str) -> tuple[str, int]:
    """``host:port`` (or ``ray://host:port``) → (host, port); anything else is refused."""
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise TasksError(f"--ray {address}: not a cluster address (host:port of the head node)")
    return host.strip("[]"), int(port)


def check_reachable(address: str, timeout: float = CONNECT_SECONDS) -> None:
    """Refuse an address nothing answers on within ``timeout`` seconds, before any work."""
    host, port = host_port(address)
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as e:
        reason = e.strerror or type(e).__name__
        raise TasksError(f"--ray {address}: no Ray cluster answers there ({reason})") from None


def _import_ray():
    """Ray itself, or one line naming the extra that brings it."""
    try:
        import ray
    except ImportError:
        raise TasksError("--ray needs the ray package: pip install 'hcsf-study[cluster]'") from None
    return ray


def _map_on_ray(fn: Callable[[T], R], items: Sequence[T], address: str) -> list[R]:
    """Run the items as Ray tasks on the existing cluster at ``address``; results in item order.

    Never starts a cluster: an address nothing answers on is refused before any task is sent.
    A task whose worker dies is re-run (up to `RAY_RETRIES` times); each result is stored under
    its item's index once, so nothing is counted twice. The driver disconnects afterwards.
    """
    check_reachable(address)
    ray = _import_ray()
    if not items:
        return []
    ray.init(address=address, logging_level="WARNING", log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_retries=RAY_RETRIES, retry_exceptions=False)(fn)
        index = {task.remote(item): i for i, item in enumerate(items)}
        results: dict[int, R] = {}
        pending = list(index)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                results[index[ref]] = _result(ray, ref)
        return [results[i] for i in range(len(items))]
    finally:
        ray.shutdown()


def _result(ray, ref):
    """A task's result; an error the work itself raised comes back as it would locally."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as e:
        if isinstance(e.cause, Exception):
            raise e.cause from None
        raise

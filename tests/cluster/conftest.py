"""The Ray tests' cluster (local_cluster.py): two CPUs, a loopback-only network namespace, for
the whole session; skipped, naming the package, only where ray is not installed."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

pytest.importorskip(
    "ray", reason="the Ray tests need the ray package (pip install 'hcsf-study[cluster]')"
)

from tests.cluster.local_cluster import RayCluster, start, stop


@pytest.fixture(scope="session")
def ray_cluster() -> Iterator[RayCluster]:
    """A two-CPU Ray head in a loopback-only namespace, stopped by killing its processes."""
    cluster = start(cpus=2)
    try:
        yield cluster
    finally:
        stop(cluster)

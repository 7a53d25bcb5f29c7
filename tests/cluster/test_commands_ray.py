"""`hcsf simulate-study --replications` and `hcsf evaluate-filters --seeds` on a real local Ray
cluster (conftest.py) give what they give on local processes, seed for seed."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import pytest

from tests.cluster.local_cluster import RayCluster, env

pytestmark = pytest.mark.slow

REPLICATIONS = ("simulate-study", "--participants", "1", "--minutes-scale", "0.01",
                "--replications", "2", "--seed", "3", "--quiet")  # fmt: skip
SEEDS = ("evaluate-filters", "--seeds", "4-5", "--minutes", "0.05", "--skills", "2",
         "--drivers", "1")  # fmt: skip


def hcsf(cluster: RayCluster, *args: object, on_ray: bool) -> str:
    """`hcsf ARGS`, as a driver in the cluster's namespace (``on_ray``) or on this machine."""
    command = [sys.executable, "-m", "hcsf.cli", *map(str, args)]
    if on_ray:
        done = cluster.run(*command, "--ray", cluster.address, timeout=600)
    else:
        import subprocess

        done = subprocess.run(command, capture_output=True, text=True, timeout=600, env=env())
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_replications_on_ray_are_the_local_replications(
    ray_cluster: RayCluster, tmp_path: Path
) -> None:
    hcsf(ray_cluster, *REPLICATIONS, "--out", tmp_path / "local", "--workers", "2", on_ray=False)
    out = hcsf(ray_cluster, *REPLICATIONS, "--out", tmp_path / "ray", on_ray=True)
    assert f"on Ray at {ray_cluster.address}" in out
    local = pd.read_csv(tmp_path / "local" / "replications.csv")
    on_ray = pd.read_csv(tmp_path / "ray" / "replications.csv")
    pd.testing.assert_frame_equal(local, on_ray)
    assert local["replication"].tolist() == [1, 2]
    assert local["seed"].nunique() == 2 and local["digest"].nunique() == 2  # two studies
    assert (local["sessions"] == 3).all() and (local["failed"].isna()).all()
    for rep in ("rep-001", "rep-002"):
        assert (tmp_path / "ray" / rep / "study.sqlite").is_file()
        steps = [p.name for p in (tmp_path / "ray" / rep / "export").iterdir()]
        assert "participants.csv" in steps
        assert not (tmp_path / "ray" / f".{rep}.partial").exists()


def without_clock(path: Path) -> pd.DataFrame:
    """A filter table without the filters' wall-time latencies (what the CPU's load decides)."""
    table = pd.read_csv(path)
    return table.drop(columns=[c for c in table if "latency" in c])


def test_filter_seeds_on_ray_are_the_local_seeds(ray_cluster: RayCluster, tmp_path: Path) -> None:
    hcsf(ray_cluster, *SEEDS, "--out", tmp_path / "local", on_ray=False)
    hcsf(ray_cluster, *SEEDS, "--out", tmp_path / "ray", on_ray=True)
    local = without_clock(tmp_path / "local" / "filters_by_seed.csv")
    pd.testing.assert_frame_equal(local, without_clock(tmp_path / "ray" / "filters_by_seed.csv"))
    assert sorted(local["seed"].unique()) == [4, 5]
    assert len(local) == 2 * 3  # two seeds × the protocol's three conditions at one skill
    one = without_clock(tmp_path / "ray" / "seed-5" / "filters.csv")
    pd.testing.assert_frame_equal(
        one, local[local["seed"] == 5].drop(columns="seed").reset_index(drop=True)
    )

"""map_tasks on a real local Ray cluster (conftest.py): the local run's results, in order; a
worker killed mid-task has its task re-run and nothing counted twice."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.cluster.local_cluster import RayCluster, env
from tests.cluster.task_fns import seeded_sum

pytestmark = pytest.mark.slow


def driver(cluster: RayCluster, *args: str) -> list:
    """Run tests/cluster/drivers.py inside the cluster's namespace; its JSON results."""
    done = cluster.run(sys.executable, "-m", "tests.cluster.drivers", *args)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def running_task(log: Path, timeout: float = 120) -> tuple[int, int]:
    """(item, worker pid) of a task that has started and not ended, from the attempts log."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        marks = [line.split() for line in log.read_text().splitlines() if line.count(" ") == 2]
        started = {(int(i), int(p)) for kind, i, p in marks if kind == "start"}
        ended = {(int(i), int(p)) for kind, i, p in marks if kind == "end"}
        if started - ended:
            return min(started - ended)
        time.sleep(0.05)
    raise AssertionError("no task started on the cluster")


def test_the_same_seeds_give_the_local_results_in_order(ray_cluster: RayCluster) -> None:
    local = [seeded_sum((i, 5)) for i in range(12)]
    assert driver(ray_cluster, "seeded", ray_cluster.address, "5") == local


def test_a_killed_worker_s_task_is_rerun_and_counted_once(
    ray_cluster: RayCluster, tmp_path: Path
) -> None:
    log = tmp_path / "attempts.log"
    log.touch()
    command = ray_cluster.command(sys.executable, "-m", "tests.cluster.drivers", "logged",
                                  ray_cluster.address, log)  # fmt: skip
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env())  # fmt: skip
    index, pid = running_task(log)
    assert pid in ray_cluster.worker_pids()  # a worker of this cluster, not any process
    os.kill(pid, signal.SIGKILL)
    out, err = proc.communicate(timeout=180)
    assert proc.returncode == 0, err[-3000:]
    assert json.loads(out.strip().splitlines()[-1]) == [i * i for i in range(6)]
    attempts = [line.split() for line in log.read_text().splitlines()]
    starts = [a[1] for a in attempts if a[0] == "start"]
    assert starts.count(str(index)) == 2  # the killed attempt and its re-run
    assert sorted(a[1] for a in attempts if a[0] == "end") == [str(i) for i in range(6)]


def test_an_error_of_the_work_itself_comes_back_as_locally(ray_cluster: RayCluster) -> None:
    assert driver(ray_cluster, "failing", ray_cluster.address, "6") == [
        "ValueError",
        "item 3 is bad",
    ]

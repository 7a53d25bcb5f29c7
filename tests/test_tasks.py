"""map_tasks: the same ordered results in this process and on local worker processes."""

from pathlib import Path

import pytest

from hcsf.tasks import (
    TasksError,
    check_reachable,
    host_port,
    map_tasks,
    ray_address_of,
    worker_count,
)


def _square_plus_seed(item: tuple[int, int]) -> int:
    value, seed = item
    return value * value + seed


def test_in_process_and_on_two_processes_agree_in_order():
    items = [(v, 7) for v in range(23)]
    assert map_tasks(_square_plus_seed, items, workers=1) == [v * v + 7 for v in range(23)]
    assert map_tasks(_square_plus_seed, items, workers=2) == [v * v + 7 for v in range(23)]


def test_no_items_no_work():
    assert map_tasks(_square_plus_seed, [], workers=2) == []


def test_worker_count_is_bounded_by_items_and_refuses_zero():
    assert worker_count(8, 3) == 3
    assert worker_count(None, 1) == 1
    with pytest.raises(TasksError, match="at least 1"):
        worker_count(0, 5)


def test_a_cluster_address_is_host_and_port():
    assert host_port("10.0.0.5:6379") == ("10.0.0.5", 6379)
    assert host_port("ray://head.lab:10001") == ("head.lab", 10001)
    for bad in ("head", "head:", ":6379", "head:port", "head:70000"):
        with pytest.raises(TasksError, match="not a cluster address"):
            host_port(bad)


def test_the_option_wins_over_ray_address_and_neither_means_local(monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert ray_address_of(None) is None
    monkeypatch.setenv("RAY_ADDRESS", "head:6379")
    assert ray_address_of(None) == "head:6379"
    assert ray_address_of("other:6379") == "other:6379"
    with pytest.raises(TasksError, match="address is empty"):
        ray_address_of(" ")


def test_an_address_nothing_answers_on_is_refused_before_any_task_runs(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{s.getsockname()[1]}"
    with pytest.raises(TasksError, match=f"--ray {address}: no Ray cluster answers"):
        check_reachable(address, timeout=1.0)
    marker = tmp_path / "ran"
    with pytest.raises(TasksError, match="no Ray cluster answers"):
        map_tasks(_touch, [str(marker)], ray_address=address)
    assert not marker.exists()


def _touch(path: str) -> None:
    Path(path).touch()


def test_local_tasks_never_load_ray(modules_after):
    loaded = modules_after(
        "from hcsf.tasks import map_tasks\nassert map_tasks(abs, [-1, 2], workers=1) == [1, 2]"
    )
    assert "hcsf.tasks" in loaded and "ray" not in loaded


def test_without_ray_installed_ray_is_named_with_its_extra(modules_after):
    code = """
import socket, sys
sys.modules["ray"] = None  # as if the cluster extra were not installed
from hcsf.tasks import TasksError, map_tasks
listener = socket.create_server(("127.0.0.1", 0))
try:
    map_tasks(abs, [1], ray_address=f"127.0.0.1:{listener.getsockname()[1]}")
except TasksError as e:
    assert str(e) == "--ray needs the ray package: pip install 'hcsf-study[cluster]'", e
else:
    raise AssertionError("ran without ray")
"""
    modules_after(code)

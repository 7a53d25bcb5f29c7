"""map_tasks: the same ordered results in this process and on local worker processes."""

import pytest

from hcsf.tasks import TasksError, map_tasks, worker_count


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

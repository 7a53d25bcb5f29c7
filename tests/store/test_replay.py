"""A recorded run read back for its replay, on SQLite and PostgreSQL: windows of steps as
columns rounded by the database, the heading as the direction of travel, the run's events with
their ticks (pauses from the audit trail), and no run of another study."""

from __future__ import annotations

import math

import pytest

from hcsf.store.db import read_only
from hcsf.store.replay import (
    WINDOW_COLUMNS,
    RunNotFound,
    _headings,
    find_run,
    run_events,
    step_window,
)
from tests.web.replay_run import participant, record_run


@pytest.fixture
def run_id(engine, protocol) -> int:
    participant(engine, protocol, "P001")
    return record_run(engine, protocol, "P001", 1, 120, failure_at=60, pause_at=30)


def test_a_window_holds_the_asked_steps_rounded_to_four_digits(engine, run_id):
    with read_only(engine) as s:
        columns = step_window(s, run_id, 50, 70)
        everything = step_window(s, run_id, 0, 10_000)
        beyond = step_window(s, run_id, 500, 600)
    assert list(columns) == list(WINDOW_COLUMNS)
    assert columns["step"] == list(range(50, 70))
    assert columns["margin"][10] == -0.8 and columns["margin"][0] > 0
    assert set(columns["intervened"]) <= {0, 1} and all(
        type(v) is int for v in columns["intervened"]
    )
    assert all(round(v, 4) == v for v in columns["t"] + columns["lam"] + columns["steer"])
    assert everything["step"] == list(range(120))
    assert beyond == {name: [] for name in WINDOW_COLUMNS}


def test_the_heading_is_the_direction_of_travel_held_over_a_standstill_and_a_jump():
    xs = [0.0, 1.0, 1.0, 1.0, 101.0, 101.0, 101.0]
    ys = [0.0, 0.0, 1.0, 1.0, 1.0, 2.0, 2.0]
    assert _headings(xs, ys) == pytest.approx(
        [0.0, math.pi / 2, math.pi / 2, math.pi / 2, math.pi / 2, math.pi / 2, math.pi / 2]
    )
    assert _headings([5.0, 5.0], [5.0, 5.0]) == [0.0, 0.0]  # it never moved: facing +x


def test_the_events_come_in_time_order_with_their_ticks_and_the_pauses(engine, run_id):
    with read_only(engine) as s:
        events = [(e.kind, e.step) for e in run_events(s, run_id)]
    assert events == [("pause", 30), ("out_of_track", 60), ("reset", 63)]


def test_a_run_of_another_study_is_not_found(engine, run_id, protocol):
    with read_only(engine) as s:
        assert find_run(s, protocol.study.id, run_id).steps == 120
        with pytest.raises(RunNotFound, match=f"no recorded run {run_id} in study 'elsewhere'"):
            find_run(s, "elsewhere", run_id)

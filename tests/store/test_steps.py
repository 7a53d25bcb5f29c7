"""The step writer: one transaction per batch, nothing lost on close, bad rows refused up front."""

from __future__ import annotations

import math

import pytest
from sqlalchemy import func, select

from hcsf.store.db import transaction
from hcsf.store.session_models import Step
from hcsf.store.steps import StepWriteError, StepWriter
from tests.store.helpers import make_run, step_row


def _count(engine, run_id: int) -> int:
    with transaction(engine) as s:
        return s.scalar(select(func.count()).where(Step.session_run_id == run_id))


def test_rows_are_written_in_batches_and_the_rest_on_close(engine, study_id):
    run_id = make_run(engine, study_id)
    with StepWriter(engine, run_id, batch_rows=100) as writer:
        writer.extend(step_row(i) for i in range(250))
        assert _count(engine, run_id) == 200  # two full batches; 50 still buffered
    assert _count(engine, run_id) == 250 and writer.rows_written == 250
    with transaction(engine) as s:
        first = s.get(Step, (run_id, 0))
        assert (first.intervened, first.lam, first.lap) == (True, 0.25, 1)


def test_an_old_batch_is_flushed_within_max_age(engine, study_id):
    now = [0.0]
    run_id = make_run(engine, study_id)
    writer = StepWriter(engine, run_id, batch_rows=10_000, max_age_s=1.0, clock=lambda: now[0])
    for i in range(30):  # one second at 30 Hz
        now[0] = i / 30
        writer.append(step_row(i))
    assert _count(engine, run_id) == 0
    now[0] = 1.0
    writer.append(step_row(30))
    assert _count(engine, run_id) == 31


def test_missing_filter_values_are_stored_as_null(engine, study_id):
    run_id = make_run(engine, study_id)
    with StepWriter(engine, run_id) as writer:
        writer.append(step_row(0, q_human=None, v=float("nan"), lam=None, latency_ms=None,
                               opponent_distance=None))  # fmt: skip
    with transaction(engine) as s:
        stored = s.get(Step, (run_id, 0))
    assert stored.q_human is None and stored.lam is None
    assert stored.v is None or math.isnan(stored.v)


@pytest.mark.parametrize(
    ("column", "value"),
    [("margin", float("nan")), ("x", float("inf")), ("speed", None), ("t", "fast")],
)
def test_a_malformed_step_is_refused_and_the_rest_kept(engine, study_id, column, value):
    run_id = make_run(engine, study_id)
    with StepWriter(engine, run_id, batch_rows=10) as writer:
        writer.extend(step_row(i) for i in range(5))
        with pytest.raises(StepWriteError, match=f"step 5: column '{column}'"):
            writer.append(step_row(5, **{column: value}))
        writer.extend(step_row(i) for i in range(6, 12))
    assert _count(engine, run_id) == 11


def test_a_step_without_a_column_is_refused(engine, study_id):
    run_id = make_run(engine, study_id)
    row = step_row(0)
    del row["margin"]
    with pytest.raises(StepWriteError, match="lacks column 'margin'"):
        StepWriter(engine, run_id).append(row)

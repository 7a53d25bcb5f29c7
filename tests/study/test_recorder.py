"""The recorder: a filter's decision and a tick become one storable, exportable step row."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hcsf.safety.filters import FilterParams, make_filter
from hcsf.store.db import transaction
from hcsf.store.export import export_study
from hcsf.store.sessions import finish_session
from hcsf.store.step_columns import NAMES
from hcsf.store.steps import StepWriter
from hcsf.study.recorder import Tick, step_row
from hcsf_analysis.load import load_export
from tests.safety.monitors import interesting_monitor
from tests.store.helpers import make_run


def _tick(step: int, opponent_distance: float | None = 22.5) -> Tick:
    return Tick(step=step, t=step / 30, margin=1.5, x=10.0, y=-3.0, z=0.25, speed=31.0,
                opponent_distance=opponent_distance, lap=2)  # fmt: skip


@pytest.fixture(scope="module")
def hcsf_decisions():
    """HCSF decisions for random states, with the candidate chosen in the segment's middle."""
    monitor = interesting_monitor()
    hcsf = make_filter("hcsf", monitor, FilterParams(n_candidates=200))
    rng = np.random.default_rng(0)
    decisions = [
        hcsf.decide(rng.normal(size=monitor.obs_dim), rng.uniform(-1, 1, 3)) for _ in range(40)
    ]
    return hcsf, [d for d in decisions if 0 < d.candidate_index < 199]


def test_an_hcsf_decision_keeps_its_candidate_and_constraint(hcsf_decisions) -> None:
    _, decisions = hcsf_decisions
    d = decisions[0]
    row = step_row(d, _tick(7))
    assert tuple(row) == NAMES
    assert (row["step"], row["t"], row["lap"], row["speed"]) == (7, 7 / 30, 2, 31.0)
    assert [row["human_steer"], row["human_throttle"], row["human_brake"]] == d.u_human.tolist()
    assert [row["steer"], row["throttle"], row["brake"]] == d.u.tolist()
    assert row["intervened"] is True and row["fault"] is None
    assert row["candidate_index"] == d.candidate_index
    assert row["lam"] == pytest.approx(d.candidate_index / 199)
    assert row["constraint_met"] is True
    assert (row["q_human"], row["v"]) == (d.q_human, d.v)
    assert row["latency_ms"] == pytest.approx(d.latency_s * 1e3)


def test_a_filter_without_candidates_leaves_them_empty() -> None:
    d = make_filter("none", None).decide(np.zeros(133), np.array([0.1, 0.5, -1.0]))
    row = step_row(d, _tick(0, opponent_distance=None))
    assert row["intervened"] is False and row["lam"] == 0.0
    assert [row[c] for c in ("q_human", "v", "candidate_index", "constraint_met", "fault")] == [
        None
    ] * 5
    assert row["opponent_distance"] is None


def test_a_refused_input_is_recorded_storable_with_its_fault() -> None:
    f = make_filter("none", None)
    d = f.decide_or_fallback(np.zeros(133), np.array([math.nan, 1.5, 0.0]))
    row = step_row(d, _tick(3))
    assert "u_human" in row["fault"] and row["intervened"] is True
    # The NaN channel is recorded as the applied value, the others as given (1.5 clipped).
    applied = [row["steer"], row["throttle"], row["brake"]]
    assert row["human_steer"] == applied[0]
    assert (row["human_throttle"], row["human_brake"]) == (1.0, 0.0)
    assert all(math.isfinite(v) for v in (*applied, row["human_steer"]))


def test_rows_are_written_exported_and_read_back_by_the_analysis(
    engine, study_id, tmp_path, hcsf_decisions
) -> None:
    hcsf, decisions = hcsf_decisions
    fault = hcsf.decide_or_fallback(np.full(133, np.inf), np.zeros(3))
    plain = make_filter("none", None).decide(np.zeros(133), np.zeros(3))
    sequence = [decisions[0], fault, plain]
    run_id = make_run(engine, study_id)
    with StepWriter(engine, run_id) as writer:
        writer.extend(step_row(d, _tick(i)) for i, d in enumerate(sequence))
    with transaction(engine) as s:
        finish_session(s, run_id, "completed", 0.1, "tester")
    out = export_study(engine, study_id, tmp_path / "export", "tester").path
    steps = load_export(out).steps
    assert steps["candidate_index"].tolist()[0] == decisions[0].candidate_index
    assert steps["candidate_index"].isna().tolist() == [False, True, True]
    assert steps["constraint_met"].tolist()[0] is True
    assert steps["constraint_met"].isna().tolist() == [False, True, True]
    assert steps["fault"].astype(str).tolist() == ["", fault.fault, ""]
    assert "observation" in fault.fault
    np.testing.assert_allclose(steps["lam"], [decisions[0].lam, 1.0, 0.0])

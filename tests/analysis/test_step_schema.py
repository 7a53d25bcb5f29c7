"""The analysis's reading of steps.parquet agrees with the platform's one declaration.

``hcsf_analysis`` may not import ``hcsf`` (test_boundary.py), so it keeps its own list of
step columns; this test, which may import both, holds the two together.
"""

from __future__ import annotations

from hcsf.store.step_columns import EXPORT_KEYS, STEP_COLUMNS
from hcsf_analysis.schema import FILES, STEPS


def test_the_analysis_reads_every_declared_step_column_by_name_type_and_order() -> None:
    declared = [(c.name, c.type) for c in (*EXPORT_KEYS, *STEP_COLUMNS)]
    assert [(c.name, c.kind) for c in STEPS] == declared
    assert FILES["steps.parquet"] is STEPS


def test_a_value_the_platform_may_leave_empty_is_accepted_empty() -> None:
    accepted_empty = {c.name for c in STEPS if c.nullable}
    assert {c.name for c in STEP_COLUMNS if c.nullable} <= accepted_empty


def test_the_decision_columns_are_optional_for_exports_from_elsewhere() -> None:
    optional = {c.name for c in STEPS if not c.required}
    assert {"lam", "latency_ms", "candidate_index", "constraint_met", "fault"} <= optional

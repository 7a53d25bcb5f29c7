"""The analysis's reading of the export agrees with the platform's one declaration.

``hcsf_analysis`` may not import ``hcsf`` (test_boundary.py), so it keeps its own copy of the
columns of sessions.csv, steps.parquet and events.csv; this test, which may import both,
holds the two equal in names, order, types, bounds, nullability and allowed values.
"""

from __future__ import annotations

import pytest

from hcsf.store import export_columns
from hcsf.store.step_columns import Column
from hcsf_analysis import schema
from hcsf_analysis.schema import FILES, STEPS

SHARED = ("sessions.csv", "steps.parquet", "events.csv")


def _platform(c: Column) -> tuple:
    return (c.name, c.type, c.lo, c.hi, c.nullable, tuple(c.choices))


def _analysis(c: schema.Column) -> tuple:
    return (c.name, c.kind, c.lo, c.hi, c.nullable, tuple(c.choices))


def test_every_shared_file_is_declared_on_both_sides() -> None:
    assert set(SHARED) == set(export_columns.FILES)
    assert set(SHARED) <= set(FILES)


@pytest.mark.parametrize("file", SHARED)
def test_the_analysis_copy_equals_the_declaration(file: str) -> None:
    declared = [_platform(c) for c in export_columns.FILES[file]]
    assert [_analysis(c) for c in FILES[file]] == declared


def test_the_signed_gaps_have_no_lower_bound() -> None:
    gaps = {c.name: c for c in STEPS if c.name in ("margin", "opponent_distance")}
    assert all(c.lo is None and c.hi is None for c in gaps.values())
    assert gaps["opponent_distance"].nullable and not gaps["margin"].nullable


def test_the_decision_columns_are_optional_for_exports_from_elsewhere() -> None:
    optional = {c.name for c in STEPS if not c.required}
    assert {"lam", "latency_ms", "candidate_index", "constraint_met", "fault"} <= optional
    assert {"participant", "session", "step", "t", "x", "opponent_distance"}.isdisjoint(optional)


def test_a_copy_that_drifts_is_caught() -> None:
    """The comparison bites: the old minimum 0 on opponent_distance differs from the platform."""
    drifted = [
        schema.Column("opponent_distance", "float", nullable=True, lo=0.0)
        if c.name == "opponent_distance"
        else c
        for c in STEPS
    ]
    declared = [_platform(c) for c in export_columns.FILES["steps.parquet"]]
    assert [_analysis(c) for c in drifted] != declared

"""The fast path (`power.fast`: the procedure on a simulated study's arrays) against the
report's own path on the same study's frames: the same verdicts and omnibus tests."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hcsf_analysis.power.fast import NotMirrored, fast_records
from hcsf_analysis.power.pilot import CLAIM_KEYS
from hcsf_analysis.power.run import PowerPlan, prepare
from hcsf_analysis.power.simulate import (
    run_batch,
    run_study,
    run_study_reference,
    simulate_study,
    study_batches,
)

pytestmark = pytest.mark.filterwarnings("ignore")

EFFECTS = ["failures_per_min=-0.4", "agency=0.8", "id_mean=-0.3"]


def _plan(pilot: Path, sizes: str, studies: int) -> PowerPlan:
    return prepare(pilot, sizes, studies, 2026, EFFECTS)


@pytest.fixture(scope="module")
def plan(pilot_export: Path) -> PowerPlan:
    """Two studies of 9 and two of 30 from the shared pilot (its fit done once)."""
    return _plan(pilot_export, "9,30", 2)


def test_two_studies_get_the_report_paths_verdicts(plan: PowerPlan):
    for task in plan.tasks[2:]:
        assert run_study(task) == run_study_reference(task)


@pytest.mark.slow  # 30 studies through the report's path (about a second each)
def test_thirty_seeded_studies_get_the_report_paths_verdicts(pilot_export: Path):
    plan = _plan(pilot_export, "30,83", 15)
    fast = [run_study(t) for t in plan.tasks]
    assert fast == [run_study_reference(t) for t in plan.tasks]
    verdicts = {v for o in fast for v in o.verdicts.values()}
    assert len(verdicts) >= 3  # the studies reach several verdicts, not one by default
    assert any(o.significant[name] for o in fast for name in o.significant)


def test_a_study_the_fast_path_does_not_mirror_goes_through_the_report(plan: PowerPlan):
    fit = plan.spec.fits["failures_per_min"]
    only_two = {cell: m for cell, m in fit.means.items() if cell[1] == 2}
    spec = replace(
        plan.spec, fits={**plan.spec.fits, "failures_per_min": replace(fit, means=only_two)}
    )
    task = replace(plan.tasks[2], spec=spec)
    study = simulate_study(spec, 30, np.random.default_rng(task.seed))
    scope = spec.table.scope(spec.conditions, CLAIM_KEYS)
    with pytest.raises(NotMirrored, match="failures_per_min"):
        fast_records(study, spec.procedure, spec.conditions.codes, scope)
    assert run_study(task) == run_study_reference(task)


def test_batches_keep_every_study_and_its_seed_in_order(plan: PowerPlan):
    tasks = plan.tasks
    batches = study_batches(tasks, 3)
    assert [len(b.tasks) for b in batches] == [3, 1]
    outcomes = [o for b in batches for o in run_batch(b)]
    assert outcomes == [run_study(t) for t in tasks]
    with pytest.raises(ValueError, match="at least one study"):
        study_batches(tasks, 0)

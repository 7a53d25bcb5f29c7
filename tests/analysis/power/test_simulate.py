"""Simulated studies through the report's own procedure, held to closed-form power.

A planted effect on one metric, analysed as `hcsf analyze` analyses, must be detected by
its omnibus test as often as statsmodels' closed form for a plain one-way ANOVA says; with
no effect, 5% of the time. For a measure taken in sessions 1 and 2 the change-score ANOVA
(and the mixed ANOVA's interaction, the same F with two sessions) is that plain one-way
ANOVA on change scores, whose variance is twice the residual.
"""

from __future__ import annotations

import numpy as np
import pytest
from statsmodels.stats.power import FTestAnovaPower

from hcsf_analysis.power.design import Effect, group_sizes
from hcsf_analysis.power.pilot import MetricFit
from hcsf_analysis.power.simulate import PowerSpec, run_study, simulate_frames, study_tasks
from hcsf_analysis.power.summary import wilson
from hcsf_analysis.synthetic import SyntheticConfig

CONDITIONS = SyntheticConfig().study_conditions()
GROUPS = CONDITIONS.codes
SINGLE = "id_mean: one-way ANOVA, session 2"
CHANGE = "failures_per_min change: one-way ANOVA"
INTERACTION = "failures_per_min: mixed ANOVA interaction"


def _spec(delta: float) -> PowerSpec:
    """Two metrics with unit variance of what their omnibus test compares, and ``delta``
    planted on HCSF in session 2."""
    single = MetricFit("id_mean", {(g, 2): 0.0 for g in GROUPS}, 0.0, 0.0, 1.0, "given", 0, 0)
    repeated = MetricFit("failures_per_min", {(g, s): 0.5 for g in GROUPS for s in (1, 2)},
                         0.7, 0.0, 0.5, "given", 0, 0)  # fmt: skip
    spec = PowerSpec({"id_mean": single, "failures_per_min": repeated}, CONDITIONS)
    return spec.with_effects([Effect("id_mean", delta), Effect("failures_per_min", delta)])


def _closed_form(delta: float, sd: float, n: int) -> float:
    """statsmodels' power of the one-way ANOVA of HCSF + delta against two groups at 0."""
    sizes = np.array(list(group_sizes(n, CONDITIONS).values()), float)
    means = np.array([delta, 0.0, 0.0])
    grand = (sizes * means).sum() / n
    f = np.sqrt((sizes / n * (means - grand) ** 2).sum()) / sd
    return float(FTestAnovaPower().power(effect_size=f, nobs=n, alpha=0.05, k_groups=3))


def _rates(delta: float, n: int, studies: int, seed: int) -> dict[str, tuple[int, int]]:
    outcomes = [run_study(t) for t in study_tasks(_spec(delta), [n], studies, seed)]
    return {
        test: (sum(o.significant[test] for o in outcomes), studies)
        for test in (SINGLE, CHANGE, INTERACTION)
    }


def test_a_study_is_shaped_as_the_report_reads_it_and_has_its_groups():
    metrics, likert = simulate_frames(_spec(0.5), 83, np.random.default_rng(0))
    assert likert.empty
    per_group = metrics[metrics["session"] == 2].groupby("group")["participant"].nunique()
    assert per_group.to_dict() == group_sizes(83, CONDITIONS)
    assert metrics.loc[metrics["session"] == 1, "id_mean"].isna().all()
    assert metrics[["failures_per_min"]].notna().all().all()


def test_the_same_task_gives_the_same_study():
    task = study_tasks(_spec(0.3), [30, 83], 3, seed=11)[4]
    assert (task.participants, task.index) == (83, 1)
    assert run_study(task) == run_study(task)


@pytest.mark.slow  # 300 studies
def test_a_planted_effect_at_83_has_the_closed_form_power():
    delta = 0.6
    rates = _rates(delta, 83, 300, seed=2026)
    expected = {
        SINGLE: _closed_form(delta, 1.0, 83),
        CHANGE: _closed_form(delta, 1.0, 83),  # change variance 2 × 0.5
        INTERACTION: _closed_form(delta, 1.0, 83),
    }
    for test, (hits, studies) in rates.items():
        low, high = wilson(hits, studies, 0.99)
        assert low <= expected[test] <= high, (test, hits / studies, expected[test])
    assert 0.5 < expected[SINGLE] < 0.8  # a power that tells a wrong variance apart


@pytest.mark.slow  # 400 studies
def test_a_null_metric_is_significant_five_percent_of_the_time():
    for test, (hits, studies) in _rates(0.0, 83, 400, seed=7).items():
        low, high = wilson(hits, studies, 0.99)
        assert low <= 0.05 <= high, (test, hits / studies)

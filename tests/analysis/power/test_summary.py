"""Verdict counts as power with Monte-Carlo intervals, and the files of a run."""

from __future__ import annotations

import pytest
from statsmodels.stats.proportion import proportion_confint

from hcsf_analysis.hypotheses import VERDICTS
from hcsf_analysis.power.simulate import StudyOutcome
from hcsf_analysis.power.summary import needed_sizes, power_table, wilson


@pytest.mark.parametrize(("hits", "trials"), [(0, 10), (8, 10), (50, 1000), (1000, 1000)])
def test_wilson_matches_statsmodels(hits: int, trials: int):
    low, high = proportion_confint(hits, trials, alpha=0.05, method="wilson")
    assert wilson(hits, trials) == pytest.approx((low, high), abs=1e-12)


def _outcomes(n: int, supported: int, total: int) -> list[StudyOutcome]:
    return [
        StudyOutcome(n, k, {"H1: a claim": "supported" if k < supported else "mixed"}, {})
        for k in range(total)
    ]


def test_the_table_has_every_verdict_per_claim_and_size_and_the_smallest_n():
    outcomes = _outcomes(30, 5, 10) + _outcomes(60, 9, 10)
    table = power_table(outcomes, (30, 60))
    assert list(table.columns) == ["claim", "participants", "verdict", "probability",
                                   "ci_low", "ci_high"]  # fmt: skip
    assert len(table) == 2 * len(VERDICTS)
    assert table.groupby("participants")["probability"].sum().tolist() == [1.0, 1.0]
    row = table[(table.participants == 60) & (table.verdict == "supported")].iloc[0]
    assert row.probability == 0.9 and row.ci_low < 0.9 < row.ci_high
    assert needed_sizes(table) == {"H1: a claim": 60}

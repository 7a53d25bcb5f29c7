"""The between-group tests from means, SDs and ns, each against an independent
implementation on the raw values (scipy, statsmodels) or a published value."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from hcsf_analysis.stats import one_way_anova, tost
from hcsf_analysis.summary_stats import (
    anova_from_summary,
    f_sf,
    t_cdf,
    t_ppf,
    tost_from_summary,
    tukey_from_summary,
    welch_from_summary,
)

# Pain threshold per hair colour (McClave & Dietrich 1991; pingouin's "anova" dataset):
# published F(3, 15) = 6.79, p = .0041.
HAIR = {
    "Light Blond": [62, 60, 71, 55, 48],
    "Dark Blond": [63, 57, 52, 41, 43],
    "Light Brunette": [42, 50, 41, 37],
    "Dark Brunette": [32, 39, 51, 30, 35],
}


def _summaries(groups: dict[str, list[float]]) -> tuple[list[str], list, list, list]:
    """Labels, means, sample SDs and ns of each group, as a paper's table prints them."""
    labels = list(groups)
    values = [np.asarray(groups[g], dtype=float) for g in labels]
    return (
        labels,
        [v.mean() for v in values],
        [v.std(ddof=1) for v in values],
        [len(v) for v in values],
    )


def test_the_anova_from_summaries_gives_the_published_f_and_the_raw_anova() -> None:
    _, means, sds, ns = _summaries(HAIR)
    r = anova_from_summary(means, sds, ns)
    assert (r["df1"], r["df2"]) == (3, 15)
    assert r["F"] == pytest.approx(6.791, abs=5e-4) and r["p"] == pytest.approx(0.0041, abs=5e-5)
    values = [x for g in HAIR.values() for x in g]
    groups = [g for g, xs in HAIR.items() for _ in xs]
    raw = one_way_anova(values, groups)
    assert r["F"] == pytest.approx(raw["F"]) and r["np2"] == pytest.approx(raw["np2"])


def test_tukey_from_summaries_equals_scipys_tukey_hsd_on_the_values() -> None:
    labels, means, sds, ns = _summaries(HAIR)
    table = tukey_from_summary(labels, means, sds, ns)
    ref = sps.tukey_hsd(*[np.asarray(HAIR[g], dtype=float) for g in labels])
    for row in table.itertuples():
        i, j = labels.index(row.a), labels.index(row.b)
        assert row.p == pytest.approx(ref.pvalue[i, j], abs=1e-6)
        assert row.diff == pytest.approx(means[i] - means[j])
    assert set(table["df"]) == {15} and set(table["k"]) == {4}


def test_welch_from_summaries_equals_scipys_ttest_from_stats() -> None:
    r = welch_from_summary(2.17, 0.54, 29, 2.28, 0.68, 25)
    ref = sps.ttest_ind_from_stats(2.17, 0.54, 29, 2.28, 0.68, 25, equal_var=False)
    assert r["t"] == pytest.approx(ref.statistic) and r["p"] == pytest.approx(ref.pvalue)
    assert np.isnan(welch_from_summary(1.0, 0.5, 1, 2.0, 0.5, 10)["p"])  # a group of one


def test_tost_from_summaries_equals_statsmodels_ttost_and_the_raw_tost() -> None:
    from statsmodels.stats.weightstats import ttost_ind

    rng = np.random.default_rng(4)
    a, b = rng.normal(3.0, 0.8, 30), rng.normal(3.1, 1.1, 24)
    r = tost_from_summary(a.mean(), a.std(ddof=1), len(a), b.mean(), b.std(ddof=1), len(b), 0.5)
    assert r["p"] == pytest.approx(ttost_ind(a, b, -0.5, 0.5, usevar="unequal")[0])
    raw = tost(a, b, margin=0.5)
    assert {k: r[k] for k in ("p", "ci_low", "ci_high", "df")} == pytest.approx(
        {k: raw[k] for k in ("p", "ci_low", "ci_high", "df")}
    )


def test_bad_summaries_are_refused_naming_the_problem() -> None:
    with pytest.raises(ValueError, match="same length"):
        anova_from_summary([1.0, 2.0], [0.5], [10, 10])
    with pytest.raises(ValueError, match="n ≥ 1"):
        tukey_from_summary(["a", "b"], [1.0, 2.0], [0.5, 0.5], [10, 0])
    with pytest.raises(ValueError, match=r"margin must be greater than 0, got -0\.5"):
        tost_from_summary(1.0, 0.5, 10, 1.0, 0.5, 10, margin=-0.5)


def test_a_raw_anova_and_its_summary_agree_on_constant_and_single_value_groups() -> None:
    """Edge cases go through the same code: no variation gives no F; a group of one adds no
    within-group variance."""
    assert np.isnan(one_way_anova([1.0, 1.0, 1.0, 1.0], ["a", "a", "b", "b"])["F"])
    frame = pd.DataFrame({"y": [1.0, 2.0, 3.0, 5.0], "g": ["a", "a", "a", "b"]})
    raw = one_way_anova(frame["y"], frame["g"])
    summary = anova_from_summary([2.0, 5.0], [1.0, np.nan], [3, 1])
    assert raw["F"] == pytest.approx(summary["F"]) and raw["df2"] == summary["df2"] == 2


def test_the_f_and_t_tails_are_scipy_stats_own_numbers() -> None:
    rng = np.random.default_rng(0)
    for _ in range(2000):
        f, d1, d2 = rng.exponential(3.0), int(rng.integers(1, 6)), int(rng.integers(1, 300))
        t, df, q = rng.normal(0.0, 4.0), rng.uniform(0.5, 300.0), rng.uniform(0.001, 0.999)
        assert f_sf(f, d1, d2) == float(sps.f.sf(f, d1, d2))
        assert t_cdf(t, df) == float(sps.t.cdf(t, df))
        assert t_ppf(q, df) == float(sps.t.ppf(q, df))
    assert f_sf(np.inf, 2, 10) == 0.0
    assert np.isnan(f_sf(np.nan, 2, 10)) and np.isnan(t_cdf(1.0, 0.0))

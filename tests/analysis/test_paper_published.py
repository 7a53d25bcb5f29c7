"""The paper's published summary statistics, fed to the report's tests, give the verdicts
the paper states about them (tests/analysis/data/paper_published.toml holds the numbers).

What the published numbers allow to check is little: the paper prints means and SDs per
group only for the initial skill (its Table I), so only the group balance can be
recomputed. Claims the published numbers do NOT allow to check (no test here, and why):

- H1/H2 robustness (out-of-track, collisions, failures per minute), the four core Likert
  scores and their changes, the filter-specific ratings, average I.D. and jerk, and the
  final lap times: published only as figures (bar and box plots with stars), with no mean,
  SD, F or p in the text;
- "HCSF has a significantly lower average I.M. than LRSF" (0.184 vs 0.305) and the
  intervention frequencies (30.3% vs 19.7%): means without SDs (and no test is claimed for
  the frequencies), so no test statistic can be recomputed;
- Cronbach's alpha per metric: the values need the item answers, and the paper's reading
  of them (≥ 0.70 acceptable) is a threshold, not a test.
"""

from __future__ import annotations

import tomllib
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

from hcsf_analysis.stats import holm
from hcsf_analysis.summary_stats import (
    anova_from_summary,
    tost_from_summary,
    tukey_from_summary,
)

PUBLISHED = tomllib.loads(
    (Path(__file__).parent / "data" / "paper_published.toml").read_text(encoding="utf-8")
)
SKILL = PUBLISHED["skill"]
LIKERT_MARGIN = 0.5
"""The report's default equivalence margin on a 1–5 scale (docs/analysis.md)."""


def test_the_published_group_sizes_are_the_papers_83_participants() -> None:
    """Table I's groups add up to section VI's 83 participants, 25–29 per group."""
    assert sum(SKILL["n"]) == PUBLISHED["participants"]["total"] == 83
    assert (min(SKILL["n"]), max(SKILL["n"])) == (25, 29)


def test_initial_skill_does_not_differ_between_the_groups() -> None:
    """The paper: 'A one-way ANOVA followed by Tukey's HSD indicates that p-values for
    comparisons between any two groups exceed 0.80'."""
    anova = anova_from_summary(SKILL["mean"], SKILL["sd"], SKILL["n"])
    assert (anova["df1"], anova["df2"]) == (2, 80) and anova["p"] > 0.05
    pairs = tukey_from_summary(SKILL["groups"], SKILL["mean"], SKILL["sd"], SKILL["n"])
    assert len(pairs) == 3 and (pairs["p"] > SKILL["tukey_p_above"]).all()
    # scipy on values with exactly the published means and SDs gives the same numbers
    values = [_with_moments(m, s, n) for m, s, n in zip(SKILL["mean"], SKILL["sd"], SKILL["n"],
                                                         strict=True)]  # fmt: skip
    assert anova["F"] == pytest.approx(sps.f_oneway(*values).statistic)
    ref = sps.tukey_hsd(*values).pvalue
    assert pairs["p"].tolist() == pytest.approx([ref[0, 1], ref[0, 2], ref[1, 2]], abs=1e-6)


def _with_moments(mean: float, sd: float, n: int) -> np.ndarray:
    """n values whose sample mean and SD are exactly ``mean`` and ``sd``."""
    z = np.linspace(-1.0, 1.0, n)
    return mean + sd * (z - z.mean()) / z.std(ddof=1)


def test_initial_skill_is_comparable_by_equivalence_within_half_a_point() -> None:
    """The paper's 'their average initial skill levels remained comparable', as the report
    would state it: every pair equivalent within ±0.5 points by TOST, Holm over the three
    pairs (a non-significant ANOVA alone would not show it)."""
    rows = list(zip(SKILL["groups"], SKILL["mean"], SKILL["sd"], SKILL["n"], strict=True))
    tests = [
        tost_from_summary(ma, sa, na, mb, sb, nb, LIKERT_MARGIN)
        for (_, ma, sa, na), (_, mb, sb, nb) in combinations(rows, 2)
    ]
    adjusted = holm([t["p"] for t in tests])
    assert (adjusted < 0.05).all(), adjusted
    assert all(t["ci_low"] > -LIKERT_MARGIN and t["ci_high"] < LIKERT_MARGIN for t in tests)


def test_a_difference_as_large_as_the_margin_would_not_be_called_comparable() -> None:
    """HCSF's published skill against a None group half a point higher (None's SD and n):
    TOST does not show equivalence, so the check above is not true of any numbers."""
    h, n = SKILL["groups"].index("HCSF"), SKILL["groups"].index("None")
    mean, sd, size = SKILL["mean"], SKILL["sd"], SKILL["n"]
    shifted = tost_from_summary(mean[h], sd[h], size[h], mean[h] + LIKERT_MARGIN, sd[n],
                                size[n], LIKERT_MARGIN)  # fmt: skip
    assert shifted["p"] > 0.05

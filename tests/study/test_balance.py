"""Table I: n, mean ± sd and the ANOVA/Tukey p-values, checked against pingouin."""

from __future__ import annotations

import warnings

import pandas as pd
import pingouin as pg
import pytest

from hcsf.study.balance import balance_table, format_balance

GROUPS = {"hcsf": [2, 2, 3, 1, 2, 3, 2], "lrsf": [1, 2, 3, 3, 2, 4], "unassisted": [2, 2, 2, 3, 1]}


def test_balance_table_matches_pingouin():
    table = balance_table(GROUPS)
    frame = pd.DataFrame([(g, s) for g, v in GROUPS.items() for s in v], columns=["group", "skill"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        anova = pg.anova(frame, dv="skill", between="group")
        tukey = pg.pairwise_tukey(frame, dv="skill", between="group")
    assert table.anova_f == pytest.approx(anova["F"].iloc[0])
    assert table.anova_p == pytest.approx(anova["p_unc"].iloc[0])
    for row in tukey.itertuples():
        assert table.tukey_p[(row.A, row.B)] == pytest.approx(row.p_tukey, abs=1e-6)
    assert [(g.group, g.n) for g in table.groups] == [("hcsf", 7), ("lrsf", 6), ("unassisted", 5)]
    assert table.groups[1].mean == pytest.approx(2.5) and table.groups[1].sd == pytest.approx(
        1.048809, 1e-5
    )


def test_format_prints_the_papers_rows():
    text = format_balance(
        balance_table(GROUPS), {"unassisted": "None", "hcsf": "HCSF", "lrsf": "LRSF"}
    )
    assert (
        "Number of participants" in text
        and "2.50±1.05" in text
        and "Tukey HSD HCSF vs None" in text
    )


def test_too_few_participants_skip_the_tests():
    table = balance_table({"hcsf": [2], "lrsf": [], "unassisted": [3, 3]})
    assert table.anova_p is None and "needs at least two" in format_balance(table)

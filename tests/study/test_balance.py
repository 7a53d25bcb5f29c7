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


def test_study_balance_reads_each_participants_current_group(engine, protocol, study_id):
    from hcsf.store.db import read_only, transaction
    from hcsf.store.models import Study
    from hcsf.store.participants import add_participant
    from hcsf.study.assignment import override
    from hcsf.study.balance import balance_labels, study_balance

    with transaction(engine) as s:
        study = s.get(Study, study_id)
        for code, skill, arm in [("P001", 2, "hcsf"), ("P002", 4, "hcsf"), ("P003", 3, "lrsf")]:
            add_participant(s, study_id, code, skill, "tester")
            override(s, protocol, study, code, arm, "test", "tester")
        override(s, protocol, study, "P002", "lrsf", "moved", "tester")  # the latest row counts
        add_participant(s, study_id, "P004", 5, "tester")  # never assigned: left out
    with read_only(engine) as s:
        table = study_balance(s, protocol)
    assert [(g.group, g.n, g.mean) for g in table.groups] == [
        ("hcsf", 1, 2.0),
        ("lrsf", 2, 3.5),
        ("unassisted", 0, pytest.approx(float("nan"), nan_ok=True)),
    ]
    assert table.anova_p is None  # a group of one: no test
    assert balance_labels(protocol) == {"hcsf": "HCSF", "lrsf": "LRSF", "unassisted": "None"}

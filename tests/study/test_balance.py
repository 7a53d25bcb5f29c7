"""Table I: n, mean ± sd and the ANOVA/Tukey p-values, checked against published values,
pingouin and the analysis package's reference implementation (hcsf_analysis.stats)."""

from __future__ import annotations

import warnings

import pandas as pd
import pytest

from hcsf.study.balance import balance_table, format_balance
from hcsf_analysis.stats import one_way_anova, tukey_hsd

GROUPS = {"hcsf": [2, 2, 3, 1, 2, 3, 2], "lrsf": [1, 2, 3, 3, 2, 4], "unassisted": [2, 2, 2, 3, 1]}


def test_balance_table_matches_pingouin(pg):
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


@pytest.fixture(scope="module")
def pg():
    """pingouin, imported when a test needs it rather than when the tests are collected
    (it pulls in statsmodels, matplotlib and seaborn: seconds on a busy machine)."""
    import pingouin

    return pingouin


@pytest.fixture(scope="module")
def hair(pg) -> pd.DataFrame:
    """Pain threshold per hair colour (McClave & Dietrich 1991), unequal n (5, 5, 5, 4): the
    data set tests/analysis/test_stats.py checks the analysis package's tests on."""
    return pg.read_dataset("anova")


def test_balance_tests_match_the_published_values(pg, hair: pd.DataFrame) -> None:
    by_colour = {g: v["Pain threshold"].tolist() for g, v in hair.groupby("Hair color")}
    table = balance_table(by_colour)
    # published: F(3, 15) = 6.79, p = .0041 (the values tests/analysis/test_stats.py uses)
    assert table.anova_f == pytest.approx(6.791407, abs=1e-6)
    assert table.anova_p == pytest.approx(0.004114, abs=1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ping = pg.pairwise_tukey(hair, dv="Pain threshold", between="Hair color")
    for row in ping.itertuples():
        assert table.tukey_p[(row.A, row.B)] == pytest.approx(row.p_tukey, abs=1e-6)


def test_balance_tests_agree_with_the_analysis_reference(hair: pd.DataFrame) -> None:
    """One statistic, two rooms: the platform's run-time table and the offline reference agree."""
    for values, groups in (
        (hair["Pain threshold"], hair["Hair color"]),
        ([s for v in GROUPS.values() for s in v], [g for g, v in GROUPS.items() for _ in v]),
    ):
        frame = pd.DataFrame({"y": values, "g": groups})
        table = balance_table({g: v["y"].tolist() for g, v in frame.groupby("g", sort=False)})
        reference = one_way_anova(frame["y"], frame["g"])
        assert table.anova_f == pytest.approx(reference["F"], rel=1e-12)
        assert table.anova_p == pytest.approx(reference["p"], rel=1e-9)
        pairs = {frozenset(pair): p for pair, p in table.tukey_p.items()}
        reference_pairs = tukey_hsd(frame["y"], frame["g"])
        assert len(reference_pairs) == len(pairs)
        for row in reference_pairs.itertuples():
            assert pairs[frozenset((row.a, row.b))] == pytest.approx(row.p, abs=1e-9)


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
    assert balance_labels(protocol) == {"hcsf": "HCSF", "lrsf": "LRSF", "unassisted": "Unassisted"}

"""Tables: the paper's group and Cronbach tables, results, and their LaTeX."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from hcsf_analysis.conditions import parse_conditions
from hcsf_analysis.labels import MetricLabels
from hcsf_analysis.procedure import _record
from hcsf_analysis.tables import cronbach_table, group_table, results_table, to_latex, write_table

from .exports import CONDITIONS, paper_conditions


def test_group_table_counts_and_skill() -> None:
    participants = pd.DataFrame(
        {
            "participant": list("abcde"),
            "group": ["hcsf", "hcsf", "lrsf", "lrsf", "unassisted"],
            "skill": [2, 4, 1, 3, 2],
        }
    )
    numeric, display = group_table(participants, conditions=paper_conditions())
    assert numeric["n"].tolist() == [2, 2, 1]
    assert numeric["skill_mean"].tolist() == [3.0, 2.0, 2.0]
    assert list(display.columns) == ["Group", "HCSF", "LRSF", "None"]
    assert display["HCSF"].tolist() == ["2", "3.00 ± 1.41"]
    assert display["None"].tolist() == ["1", "2.00 ± 0.00"]


def test_group_table_follows_the_protocol_order_and_labels_of_the_study() -> None:
    # A fourth condition listed second in the protocol: second column, under its own label.
    g09 = {"code": "hcsf_g09", "label": "HCSF (gamma 0.9)", "filter": "hcsf"}
    conditions = parse_conditions([CONDITIONS[0], g09, *CONDITIONS[1:]])
    participants = pd.DataFrame(
        {"participant": list("abcd"), "group": ["unassisted", "hcsf_g09", "lrsf", "hcsf"],
         "skill": [2, 4, 1, 3]}
    )  # fmt: skip
    numeric, display = group_table(participants, conditions=conditions)
    assert numeric["group"].tolist() == ["hcsf", "hcsf_g09", "lrsf", "unassisted"]
    assert list(display.columns) == ["Group", "HCSF", "HCSF (gamma 0.9)", "LRSF", "None"]


def test_latex_escapes_and_compiles_as_a_tabular(tmp_path: Path) -> None:
    frame = pd.DataFrame({"Metric": ["out_of_track & co"], "p": ["< .001"], "x": [None]})
    tex = to_latex(frame, "Rates in %", "tab:r")
    assert r"out\_of\_track \& co" in tex and r"Rates in \%" in tex
    assert r"\begin{tabular}{lcc}" in tex and tex.count(r"\\") == 2
    assert r"\toprule" in tex and r"\midrule" in tex and r"\bottomrule" in tex
    assert r"\hline" not in tex
    written = write_table(frame, tmp_path, "rates", "Rates")
    assert [p.name for p in written] == ["rates.csv", "rates.tex"]


def test_cronbach_and_results_display() -> None:
    recs = [
        _record(
            metric="agency",
            measure="likert",
            test="cronbach_alpha",
            session=2,
            alpha=0.716,
            ci=[0.6, 0.8],
            n=83,
        ),
        _record(
            metric="agency",
            measure="likert",
            test="mixed_anova",
            effect="interaction",
            df1=2,
            df2=80,
            F=5.123,
            p=0.008,
            np2=0.11,
            ss_type=3,
            n=83,
        ),
        _record(
            metric="agency",
            measure="likert",
            test="tukey",
            session=2,
            a="hcsf",
            b="lrsf",
            df2=80,
            p=0.0004,
            diff=0.8,
            q=5.2,
            k=3,
            d=1.1,
            ci=[0.35, 1.25],
        ),
    ]
    numeric, display = cronbach_table(recs)
    assert display.iloc[0].tolist() == [
        "Agency", "session 2", "0.716", "[0.600, 0.800]", "Feldt", "83 / 83"
    ]  # fmt: skip
    numeric, display = results_table(recs, conditions=paper_conditions())
    assert len(numeric) == 2
    mixed, tukey = display.iloc[0], display.iloc[1]
    assert mixed["Measure"] == "Agency score" and mixed["Test"] == "Mixed ANOVA"
    assert mixed["Effect / pair"] == "Group × session" and mixed["Session"] == "1 and 2"
    assert mixed["Statistic"] == "F(2, 80) = 5.12" and mixed["Effect size"] == "η²p = 0.110"
    assert mixed["p"] == ".008" and mixed["Sig."] == "**"
    assert tukey["Test"] == "Tukey HSD" and tukey["Effect / pair"] == "HCSF − LRSF"
    assert tukey["Difference [CI]"] == "0.8 [0.35, 1.25]"
    assert tukey["Statistic"] == "q(3, 80) = 5.20" and tukey["Effect size"] == "d = 1.10"
    assert tukey["p"] == "< .001" and tukey["Session"] == "2"


def test_latex_maps_unicode_symbols_to_commands() -> None:
    tex = to_latex(pd.DataFrame({"a": ["2.17 ± 0.54"], "b": ["HCSF − LRSF"]}), "c", "t")
    assert r"2.17 $\pm$ 0.54" in tex and "HCSF -- LRSF" in tex


def test_skill_caption_carries_the_skill_anova() -> None:
    from hcsf_analysis.tables import skill_caption

    anova = _record(metric="skill", measure="skill", test="anova", df1=2, df2=80, F=0.123,
                    p=0.8846, np2=0.003)  # fmt: skip
    assert skill_caption([anova]).endswith(
        "One-way ANOVA of skill across groups: F(2, 80) = 0.12, p = .885, η²p = 0.003."
    )
    assert skill_caption([]).endswith("per group.")


def test_results_caption_names_the_tests_and_sums_of_squares() -> None:
    from hcsf_analysis.tables import results_caption

    assert "Type III sums of squares" in results_caption("agency", 3)
    assert "Type II sums of squares" in results_caption("agency", 2)
    assert results_caption("over_reliance", 3).startswith("Over-reliance (sessions 1 and 3)")


def test_tables_name_the_metrics_by_the_questionnaires_labels() -> None:
    recs = [
        _record(metric="agency", measure="likert", test="cronbach_alpha", alpha=0.7, n=10,
                ci=[0.5, 0.8]),
        _record(metric="agency", measure="likert_change", test="anova", df1=2, df2=20, F=1.0,
                p=0.4, np2=0.1),
        _record(metric="agency", measure="im_mean", test="anova", df1=2, df2=20, F=1.0, p=0.4,
                np2=0.1),
    ]  # fmt: skip
    named = MetricLabels({"agency": "Sense of control"})
    numeric, display = cronbach_table(recs, named)
    assert display["Metric"].tolist() == ["Sense of control"]
    assert numeric[["metric", "label"]].values.tolist() == [["agency", "Sense of control"]]
    _, display = results_table(recs, conditions=paper_conditions(), names=named)
    assert display["Measure"].tolist() == ["Sense of control score (change)", "Average I.M."]
    assert display["Metric"].tolist() == ["agency", "agency"]  # the id splits the files
    from hcsf_analysis.tables import results_caption

    assert results_caption("agency", 3, named).startswith("Sense of control: mixed ANOVA")
    assert results_caption("agency", 3).startswith("Agency: mixed ANOVA")  # no label


def test_pooled_alpha_rows_say_sessions_and_the_bootstrap() -> None:
    pooled = _record(metric="comfort", measure="likert", test="cronbach_alpha", alpha=0.7,
                     ci=[0.6, 0.78], n=249)  # fmt: skip
    pooled.update(sessions=[1, 2, 3], participants=83, ci_method="participant-clustered "
                  "percentile bootstrap (2000 replicates, seed 0)")  # fmt: skip
    numeric, display = cronbach_table([pooled])
    row = display.iloc[0]
    assert row["Sessions"] == "pooled (sessions 1, 2, 3)"
    assert row["CI method"].startswith("participant-clustered") and "seed 0" in row["CI method"]
    assert row["n (rows / participants)"] == "249 / 83"
    assert numeric.iloc[0]["session"] == "pooled"


def test_results_carry_holm_family_and_effect_sizes() -> None:
    tost = _record(metric="agency", measure="likert", test="tost", session=2, a="hcsf",
                   b="unassisted", p=0.01, diff=0.05, d=0.06, n=54)  # fmt: skip
    tost.update(ci=[-0.2, 0.3], d_ci=[-0.47, 0.6], margin=0.5, unit="points", family="H1",
                family_size=22, p_holm=0.2)  # fmt: skip
    single = dict(tost, family="H2", family_size=1, p_holm=0.01)
    tukey = _record(metric="im", measure="im_mean", test="tukey", session=2, a="hcsf",
                    b="lrsf", p=0.001, diff=-0.1, d=-0.9, df2=56, q=4.0, k=2)  # fmt: skip
    tukey.update(d_ci=[-1.44, -0.36], groups=["hcsf", "lrsf"])
    numeric, display = results_table([tost, single, tukey], conditions=paper_conditions())
    first = numeric.iloc[0]
    assert (first["family"], first["family_size"], first["p_holm"]) == ("H1", 22, 0.2)
    assert (first["d"], first["d_ci_low"], first["d_ci_high"]) == (0.06, -0.47, 0.6)
    assert (first["ci_low"], first["margin"]) == (-0.2, 0.5)
    assert display.iloc[0]["p (Holm, family)"] == ".200 (H1, 22 tests)"
    assert display.iloc[0]["Test"] == "Equivalence (TOST)"
    assert display.iloc[0]["Effect size"] == "d = 0.06 [-0.47, 0.60]"
    assert display.iloc[1]["p (Holm, family)"] == ".010 (single test in H2: not adjusted)"
    assert display.iloc[2]["Effect / pair"] == "HCSF − LRSF (HCSF, LRSF)"
    assert numeric.iloc[2]["groups"] == "hcsf lrsf"


def test_whole_degrees_of_freedom_print_as_integers(tmp_path: Path) -> None:
    """results.csv and the display tables print F(2, 80), not F(2.0, 80.0); Welch's
    fractional df keeps its decimals; a record without a df leaves the cell empty."""
    anova = _record(metric="agency", measure="likert", test="anova", session=2, df1=2.0,
                    df2=80.0, F=3.2, p=0.046)  # fmt: skip
    tukey = _record(metric="agency", measure="likert", test="tukey", session=2, a="hcsf",
                    b="lrsf", p=0.04, diff=0.4, df2=80.0, q=3.4, k=3)  # fmt: skip
    gee = _record(metric="robustness", measure="failures_per_min", test="gee_poisson",
                  effect="interaction", df1=2.0, chi2=7.1, p=0.03, sessions=[1, 2])  # fmt: skip
    gee.update(dispersion=1.1)
    tost = _record(metric="agency", measure="likert", test="tost", session=2, a="hcsf",
                   b="lrsf", p=0.2, diff=0.1, margin=0.5, unit="points")  # fmt: skip
    tost["df2"] = 57.34  # Welch's df, as the verdicts' TOST records carry it
    numeric, display = results_table([anova, tukey, gee, tost], conditions=paper_conditions())
    numeric.to_csv(tmp_path / "results.csv", index=False)
    csv = pd.read_csv(tmp_path / "results.csv", dtype=str, keep_default_na=False)
    assert csv["df1"].tolist() == ["2", "", "2", ""]
    assert csv["df2"].tolist() == ["80", "80", "", "57.34"]
    assert display["Statistic"].tolist()[:3] == [
        "F(2, 80) = 3.20",
        "q(3, 80) = 3.40",
        "Wald χ²(2) = 7.10",
    ]

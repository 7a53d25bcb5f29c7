"""H1/H2 verdicts: difference and equivalence (TOST) pieces, Holm within each hypothesis'
family, one rule that combines the pieces, and the index's "which test carried it"."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pandas as pd
import pytest

from hcsf_analysis.conditions import Conditions, inferred_conditions, parse_conditions
from hcsf_analysis.counts import count_records
from hcsf_analysis.hypotheses import (
    CLAIMS,
    COUNT,
    adjust_families,
    combine,
    evaluate,
    evidence_records,
    judge_piece,
    prose,
    summary,
)
from hcsf_analysis.labels import LIKERT_METRICS
from hcsf_analysis.metric_table import DEFAULTS, MetricRule, MetricTable
from hcsf_analysis.metrics import likert_scores, session_metrics, step_measures
from hcsf_analysis.procedure import TRAJECTORY_REPEATED, TRAJECTORY_SINGLE, run_procedure
from hcsf_analysis.stats import holm
from hcsf_analysis.synthetic import PAPER_CONDITIONS, SyntheticConfig, synthetic_study

KEYS = (*(m.measure for m in (*TRAJECTORY_REPEATED, *TRAJECTORY_SINGLE)), *LIKERT_METRICS)


def _frames(cfg: SyntheticConfig) -> tuple[pd.DataFrame, pd.DataFrame, Conditions]:
    """Session metrics, Likert scores and conditions of a synthetic study."""
    data = synthetic_study(cfg).to_study_data()
    measures = None if data.steps.empty else step_measures(data.steps, data.events)
    metrics = session_metrics(data, measures)
    return metrics, likert_scores(data.responses, data.group_of()), data.conditions


def _judged(
    metrics: pd.DataFrame,
    likert: pd.DataFrame,
    conditions: Conditions,
    table: MetricTable | None = None,
) -> tuple[list[dict], list[dict], list[str]]:
    """(evidence records, verdicts, notes) as the report makes them."""
    table = table or MetricTable()
    notes: list[str] = []
    scope = table.scope(conditions, KEYS)
    records = run_procedure(metrics, likert, None, notes, conditions.codes, scope=scope)
    records += count_records(metrics, {"robustness": (1, 2)}, notes, conditions.codes, scope)
    evidence = evidence_records(records, metrics, likert, conditions, table, None, notes)
    return evidence, evaluate(evidence, conditions, table=table), notes


SHUFFLE_STREAM = 26
"""Labels are shuffled with a stream of their own: `synthetic_study(seed)` draws from
``default_rng(seed)``, whose first permutation could put the groups back as they were."""


def _shuffled(metrics: pd.DataFrame, likert: pd.DataFrame, seed: int):
    """The same study with the participants' group labels shuffled (sessions kept)."""
    groups = metrics.drop_duplicates("participant").set_index("participant")["group"]
    rng = np.random.default_rng([seed, SHUFFLE_STREAM])  # not the stream the study was drawn from
    new = pd.Series(rng.permutation(groups.to_numpy()), index=groups.index)
    return (
        metrics.assign(group=metrics["participant"].map(new)),
        likert.assign(group=likert["participant"].map(new)),
    )


def _claim(verdicts: list[dict], start: str) -> dict:
    return next(v for v in verdicts if v["claim"].startswith(start))


@cache
def _paper() -> tuple[pd.DataFrame, pd.DataFrame, Conditions]:
    return _frames(SyntheticConfig(steps=False, seed=3))


@pytest.mark.parametrize(
    ("pieces", "verdict"),
    [
        (["supports", "supports"], "supported"),
        (["supports", "not applicable", "supports"], "supported"),
        (["supports", "contradicts"], "mixed"),
        (["supports", "inconclusive"], "mixed"),
        (["contradicts", "inconclusive"], "not supported"),
        (["contradicts"], "not supported"),
        (["inconclusive", "inconclusive"], "inconclusive"),
        (["not tested", "not applicable"], "not testable"),
        ([], "not testable"),
    ],
)
def test_one_rule_combines_the_pieces(pieces: list[str], verdict: str) -> None:
    assert combine(pieces) == verdict


def _diff(p_holm: float, diff: float, lower_is_better: bool = False) -> dict:
    return {"p_holm": p_holm, "diff": diff, "lower_is_better": lower_is_better}


@pytest.mark.parametrize(
    ("kind", "difference", "tost_p", "expected"),
    [
        ("not_worse", _diff(0.01, 0.4), 0.5, ("supports", "difference")),
        ("not_worse", _diff(0.01, -0.4), 0.01, ("contradicts", "difference")),
        ("not_worse", _diff(0.01, 0.4, lower_is_better=True), 0.5, ("contradicts", "difference")),
        ("not_worse", _diff(0.6, 0.02), 0.01, ("supports", "tost")),
        ("not_worse", _diff(0.6, 0.02), 0.2, ("inconclusive", "neither")),
        ("improves", _diff(0.6, 0.02), 0.01, ("contradicts", "tost")),
        ("improves", _diff(0.01, -0.3, lower_is_better=True), 0.9, ("supports", "difference")),
        ("improves", _diff(0.2, 0.3), 0.4, ("inconclusive", "neither")),
    ],
)
def test_a_piece_is_judged_on_its_holm_adjusted_tests(kind, difference, tost_p, expected) -> None:
    assert judge_piece(kind, difference, {"p_holm": tost_p}) == expected


def test_holm_runs_within_each_hypothesis_family() -> None:
    evidence, _, _ = _judged(*_paper())
    families = {r["family"] for r in evidence}
    assert families == {"H1", "H2"}
    for family in families:
        members = [r for r in evidence if r["family"] == family]
        assert {r["test"] for r in members} == {"difference", "tost"}
        assert [r["p_holm"] for r in members] == pytest.approx(holm([r["p"] for r in members]))
        assert {r["family_size"] for r in members} == {len(members)}
        assert all(r["p_holm"] >= r["p"] for r in members)


def test_a_family_of_one_test_is_reported_as_such_and_not_adjusted() -> None:
    notes: list[str] = []
    records = [
        {"family": "H2", "p": 0.03},
        {"family": "H1", "p": 0.03},
        {"family": "H1", "p": 0.02},
    ]
    adjust_families(records, notes)
    assert records[0]["p_holm"] == 0.03 and records[0]["family_size"] == 1
    assert records[1]["p_holm"] == pytest.approx(0.04) and records[1]["family_size"] == 2
    assert notes == ["H2: a family of a single test, reported without adjustment."]


def test_the_difference_p_is_the_largest_along_the_procedures_gates() -> None:
    evidence, _, _ = _judged(*_paper())
    differences = [r for r in evidence if r["test"] == "difference"]
    assert differences
    for r in differences:
        assert r["p"] == max(step["p"] for step in r["chain"])
        *passed, last = r["chain"]
        assert all(step["p"] < 0.05 for step in passed)  # each gate opened the next
        last_pair = ("Tukey HSD", "GEE rate-ratio contrast")  # the pair's own test, or
        assert last["test"] in last_pair or last["p"] >= 0.05  # else the gate that closed


def test_a_planted_improvement_is_supported_by_the_difference_test() -> None:
    _, verdicts, _ = _judged(*_paper())  # failures: HCSF 0.05/min against 0.8 without a filter
    safety = _claim(verdicts, "HCSF improves safety")
    assert safety["verdict"] == "supported"
    anova = [p for p in safety["pieces"] if not p["measure"].endswith(COUNT)]
    assert all("Tukey HSD in HCSF's favour" in p["carried_by"] for p in anova)


def test_a_planted_count_effect_is_found_by_the_count_piece() -> None:
    """Failures planted at 0.05/min under HCSF against 0.8 without a filter (session 2):
    the count model's piece finds it beside the ANOVA's, with its rate ratio, in the
    Holm family of H1."""
    evidence, verdicts, _ = _judged(*_paper())
    safety = _claim(verdicts, "HCSF improves safety")
    counted = [p for p in safety["pieces"] if p["measure"].endswith(COUNT)]
    assert [p["measure"] for p in counted] == [
        "failures_per_min_count",
        "out_of_track_per_min_count",
    ]
    for piece in counted:
        assert piece["verdict"] == "supports" and piece["test"] == "difference"
        assert "GEE rate-ratio contrast in HCSF's favour (ratio of rate ratios" in piece["text"]
    failures = next(r for r in evidence if r["measure"] == "failures_per_min_count"
                    and r["test"] == "difference" and r["claim"] == safety["claim"])  # fmt: skip
    assert failures["ratio"] < 0.25 and failures["p_holm"] < 0.001
    assert failures["family"] == "H1"
    assert [step["test"] for step in failures["chain"]] == [
        "GEE Wald χ² of group × session",
        "GEE rate-ratio contrast",
    ]


def test_the_null_label_study_supports_nothing_by_absence_of_evidence() -> None:
    """The paper-effects study with its group labels shuffled (sessions kept): no claim is
    supported by a difference, and a 'does not compromise' claim only where every piece
    showed equivalence (its 90% CI inside the margin), never by non-significance."""
    metrics, likert, conditions = _paper()
    for seed in (0, 1, 2):
        evidence, verdicts, _ = _judged(*_shuffled(metrics, likert, seed), conditions)
        for v in verdicts:
            assert v["verdict"] != "supported" or v["kind"] == "not_worse"
            if v["verdict"] == "supported":
                assert all(p["test"] == "tost" for p in v["pieces"] if "test" in p)
        tost = [r for r in evidence if r["test"] == "tost" and r["p_holm"] < 0.05]
        assert all(-r["margin"] < r["ci"][0] and r["ci"][1] < r["margin"] for r in tost)
        not_worse = [v["verdict"] for v in verdicts if v["kind"] == "not_worse"]
        assert "inconclusive" in not_worse  # where the old rule said "supported"


def test_a_planted_equivalence_is_found_and_named_as_the_tost() -> None:
    """No difference between the groups, 150 participants each: agency 'is not
    compromised', carried by TOST within half a Likert point on both of its pieces."""
    sizes = {"hcsf": 150, "lrsf": 150, "unassisted": 150}
    _, verdicts, _ = _judged(*_frames(SyntheticConfig.null(steps=False, sizes=sizes, seed=5)))
    agency = _claim(verdicts, "HCSF does not compromise agency")
    assert agency["verdict"] == "supported"
    assert [p["test"] for p in agency["pieces"]] == ["tost", "tost"]
    assert all("TOST ±0.5 points: equivalent" in p["text"] for p in agency["pieces"])
    improves = [v["verdict"] for v in verdicts if v["kind"] == "improves"]
    assert "supported" not in improves


def test_a_filter_only_measure_compares_the_filter_conditions_only() -> None:
    sizes = {"hcsf": 5, "lrsf": 5, "unassisted": 5}
    cfg = SyntheticConfig(sizes=sizes, minutes=(0.5, 1.0, 0.5), seed=2)
    metrics, likert, conditions = _frames(cfg)
    records = run_procedure(metrics, likert, None, [], conditions.codes,
                            scope=MetricTable().scope(conditions, KEYS))  # fmt: skip
    im = [r for r in records if r["measure"] == "im_mean"]
    assert im and all(r["groups"] == ["hcsf", "lrsf"] for r in im)
    anova = next(r for r in im if r["test"] == "anova")
    assert anova["df1"] == 1 and anova["n"] == 10  # two groups of five
    assert all({r["a"], r["b"]} == {"hcsf", "lrsf"} for r in im if r["test"] == "tukey")
    jerk = next(r for r in records if r["measure"] == "jerk_mean" and r["test"] == "anova")
    assert jerk["df1"] == 2 and "groups" not in jerk  # a measure of every condition


def test_a_piece_that_does_not_exist_without_a_filter_is_not_applicable() -> None:
    rules = dict(DEFAULTS, jerk_mean=MetricRule("m/s^3", 0.5, ("hcsf", "lrsf")))
    table = MetricTable(rules=rules, declared=True)
    sizes = {"hcsf": 5, "lrsf": 5, "unassisted": 5}
    frames = _frames(SyntheticConfig(sizes=sizes, minutes=(0.5, 1.0, 0.5), seed=2))
    evidence, verdicts, _ = _judged(*frames, table)
    comfort = _claim(verdicts, "HCSF does not compromise comfort")
    jerk = next(p for p in comfort["pieces"] if p["measure"] == "jerk_mean")
    assert jerk["verdict"] == "not applicable" and "only under a filter" in jerk["text"]
    assert not [r for r in evidence if r["measure"] == "jerk_mean" and r["b"] == "unassisted"]


def test_the_filters_are_found_by_kind_not_by_code() -> None:
    renamed = (
        {"code": "shield", "label": "Shield", "filter": "hcsf"},
        {"code": "switch", "label": "Switch", "filter": "lrsf"},
        {"code": "plain", "label": "Plain", "filter": "none"},
    )
    cfg = SyntheticConfig(
        conditions=renamed,
        sizes={"shield": 29, "switch": 29, "plain": 25},
        failures_per_min={"shield": 0.05, "switch": 0.15, "plain": 0.8},
        filters={},
        likert_shift={},
        steps=False,
        seed=3,
    )
    cfg = replace(cfg, likert_shift={m: {} for m in LIKERT_METRICS})
    _, verdicts, _ = _judged(*_frames(cfg))
    safety = _claim(verdicts, "HCSF improves safety")
    assert safety["verdict"] == "supported" and safety["hypothesis"] == "H1"
    assert (safety["subject"], safety["other"]) == ("shield", "plain")


def test_two_conditions_of_one_kind_are_each_judged_in_their_own_family() -> None:
    g09 = {"code": "hcsf_g09", "label": "HCSF (gamma 0.9)", "filter": "hcsf", "gamma": 0.9,
           "candidates": 2000}  # fmt: skip
    sizes = {"hcsf": 20, "lrsf": 20, "unassisted": 20, "hcsf_g09": 20}
    cfg = SyntheticConfig(conditions=(*PAPER_CONDITIONS, g09), sizes=sizes, steps=False)
    evidence, verdicts, _ = _judged(*_frames(cfg))
    safety = [v["hypothesis"] for v in verdicts if v["claim"].startswith("HCSF improves safety")]
    assert safety == ["H1 (HCSF vs None)", "H1 (HCSF (gamma 0.9) vs None)"]
    assert (
        {r["family"] for r in evidence}
        == set(summary(verdicts))
        == {
            "H1 (HCSF vs None)",
            "H1 (HCSF (gamma 0.9) vs None)",
            "H2 (HCSF vs LRSF)",
            "H2 (HCSF (gamma 0.9) vs LRSF)",
        }
    )


def test_without_a_kind_or_without_declared_kinds_the_claims_are_not_testable() -> None:
    metrics, likert, _ = _paper()
    no_lrsf = parse_conditions([PAPER_CONDITIONS[0], PAPER_CONDITIONS[2]])
    keep = metrics["group"] != "lrsf"
    _, verdicts, _ = _judged(metrics[keep], likert[likert["group"] != "lrsf"], no_lrsf)
    agency = _claim(verdicts, "HCSF improves agency")
    assert agency["verdict"] == "not testable" and "'lrsf'" in agency["evidence"]
    undeclared = inferred_conditions(["hcsf", "lrsf", "unassisted"])
    _, verdicts, _ = _judged(metrics, likert, undeclared)
    assert {v["verdict"] for v in verdicts} == {"not testable"}
    assert "filter kinds" in verdicts[0]["evidence"]


def test_every_claim_lists_every_piece_beside_its_verdict() -> None:
    _, verdicts, _ = _judged(*_paper())
    assert [v["claim"] for v in verdicts] == [c.text for c in CLAIMS]
    for v, claim in zip(verdicts, CLAIMS, strict=True):
        assert [(p["metric"], p["measure"]) for p in v["pieces"]] == list(claim.measures)
        assert all(p["text"] for p in v["pieces"])


def test_prose_names_each_verdict() -> None:
    verdicts = [
        {"hypothesis": "H2", "claim": "HCSF improves agency compared with LRSF",
         "verdict": "supported"},
        {"hypothesis": "H2", "claim": "HCSF improves comfort compared with LRSF",
         "verdict": "mixed"},
        {"hypothesis": "H2", "claim": "HCSF does not compromise robustness compared with LRSF",
         "verdict": "inconclusive"},
        {"hypothesis": "H2", "claim": "HCSF improves satisfaction compared with LRSF",
         "verdict": "not supported"},
    ]  # fmt: skip
    (h2,) = prose(verdicts)
    assert h2.startswith("H2 (HCSF against LRSF) is partly supported (1 of 4 claims).")
    assert "support that HCSF improves agency compared with LRSF" in h2
    assert "mixed on whether HCSF improves comfort" in h2
    assert "Inconclusive (neither a difference nor equivalence shown): does not compromise" in h2
    assert "do not support that HCSF improves satisfaction" in h2


@pytest.mark.slow  # 40 studies of the paper's size, about a minute
def test_over_40_null_label_studies_no_claim_is_supported_more_than_5_percent() -> None:
    """Issue 29's goal: the false "supported" rate of every claim over 40 null-label
    studies (the paper's effects planted, then the labels shuffled) is at most 5% (2 of
    40). docs/analysis.md, "Measured", reports the rates (bench_null_verdicts.py)."""
    supported = {c.text: 0 for c in CLAIMS}
    count_hits: dict[tuple[str, str], int] = {}  # count pieces' significant differences
    for seed in range(40):
        metrics, likert, conditions = _frames(SyntheticConfig(steps=False, seed=seed))
        evidence, verdicts, _ = _judged(*_shuffled(metrics, likert, seed), conditions)
        for v in verdicts:
            supported[v["claim"]] += v["verdict"] == "supported"
        for r in evidence:
            if r["test"] == "difference" and r["measure"].endswith(COUNT):
                key = (r["claim"], r["measure"])
                count_hits[key] = count_hits.get(key, 0) + (r["p"] < 0.05)
    assert max(supported.values()) <= 2, supported
    # The count pieces stay within their rate: nominal 2 of 40 (unadjusted), 7 or more has
    # probability < .005 under it.
    assert count_hits and max(count_hits.values()) <= 6, count_hits


def test_a_pair_the_procedure_never_compared_is_not_called_significant() -> None:
    """The ANOVA over the groups with values is significant, but LRSF has no values of the
    measure: the HCSF vs LRSF piece is not tested, never 'significant' by its gate alone."""
    metrics, likert, conditions = _paper()
    likert = likert[~((likert["group"] == "lrsf") & (likert["metric"] == "satisfaction"))]
    evidence, verdicts, _ = _judged(metrics, likert, conditions)
    assert not [r for r in evidence if r["metric"] == "satisfaction" and r["b"] == "lrsf"]
    h2 = _claim(verdicts, "HCSF improves satisfaction compared with LRSF")
    assert h2["verdict"] == "not testable"
    assert [p["verdict"] for p in h2["pieces"]] == ["not tested", "not tested"]

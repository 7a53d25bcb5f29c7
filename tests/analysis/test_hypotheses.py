"""H1/H2 verdicts from test records."""

from __future__ import annotations

from hcsf_analysis.conditions import inferred_conditions, parse_conditions
from hcsf_analysis.hypotheses import evaluate, prose, summary
from hcsf_analysis.labels import MetricLabels
from hcsf_analysis.procedure import _record

from .exports import CONDITIONS, paper_conditions

PAPER = paper_conditions()


def _tukey(metric: str, measure: str, b: str, diff: float, p: float, session=2) -> dict:
    return _record(
        metric=metric, measure=measure, test="tukey", session=session, a="hcsf", b=b, diff=diff, p=p
    )


def _tested(metric: str, measure: str) -> dict:
    return _record(metric=metric, measure=measure, test="anova", p=0.01)


def _verdict(verdicts: list[dict], claim_start: str) -> dict:
    return next(v for v in verdicts if v["claim"].startswith(claim_start))


def test_improvement_needs_a_significant_pair_in_hcsfs_favour() -> None:
    recs = [
        _tested("robustness", "failures_per_min"),
        _tukey("robustness", "failures_per_min", "unassisted", diff=-0.7, p=0.0005),
        _tested("satisfaction", "likert"),
        _tukey("satisfaction", "likert", "unassisted", diff=-0.5, p=0.01),  # worse: no
    ]
    v = evaluate(recs, PAPER)
    assert _verdict(v, "HCSF improves safety")["verdict"] == "supported"
    evidence = _verdict(v, "HCSF improves safety")["evidence"]
    assert evidence == "Failures per minute (session 2, p < .001***)"
    assert _verdict(v, "HCSF improves satisfaction compared with no")["verdict"] == "not supported"


def test_not_compromised_fails_only_on_a_significant_pair_against_hcsf() -> None:
    recs = [
        _tested("agency", "likert"),
        _tukey("agency", "likert", "unassisted", diff=-0.2, p=0.4),
        _tested("robustness", "failures_per_min"),
        _tukey("robustness", "failures_per_min", "lrsf", diff=0.3, p=0.02),  # more failures
    ]
    v = evaluate(recs, PAPER)
    agency = _verdict(v, "HCSF does not compromise agency")
    assert agency["verdict"] == "supported" and "not a test of equivalence" in agency["evidence"]
    assert _verdict(v, "HCSF does not compromise robustness")["verdict"] == "not supported"


def test_change_scores_count_and_missing_measures_are_not_testable() -> None:
    recs = [
        _tested("agency", "likert_change"),
        _tukey("agency", "likert_change", "lrsf", diff=1.1, p=0.0001, session=None),
    ]
    v = evaluate(recs, PAPER)
    assert _verdict(v, "HCSF improves agency")["verdict"] == "supported"
    assert _verdict(v, "HCSF improves comfort")["verdict"] == "not testable"
    assert summary(v)["H2"] == "not fully testable with this export"


def test_prose_names_supported_failed_and_untested_claims() -> None:
    recs = [
        _tested("agency", "likert"),
        _tukey("agency", "likert", "lrsf", diff=0.9, p=0.002),
        _tested("robustness", "failures_per_min"),
        _tukey("robustness", "failures_per_min", "lrsf", diff=0.3, p=0.02),
    ]
    text = prose(evaluate(recs, PAPER))
    h2 = next(t for t in text if t.startswith("H2"))
    assert "support that HCSF improves agency compared with LRSF" in h2
    assert "do not support that HCSF does not compromise robustness" in h2
    assert "Not testable with this export: improves comfort" in h2


def test_the_filters_are_found_by_kind_not_by_code() -> None:
    # The same study under other codes: the verdicts follow the filter kinds.
    renamed = parse_conditions(
        [
            {"code": "shield", "label": "Shield", "filter": "hcsf"},
            {"code": "switch", "label": "Switch", "filter": "lrsf"},
            {"code": "plain", "label": "Plain", "filter": "none"},
        ]
    )
    recs = [
        _tested("robustness", "failures_per_min"),
        _record(metric="robustness", measure="failures_per_min", test="tukey", session=2,
                a="plain", b="shield", diff=0.7, p=0.0005),
    ]  # fmt: skip
    v = evaluate(recs, renamed)
    safety = _verdict(v, "HCSF improves safety")
    assert safety["verdict"] == "supported" and safety["hypothesis"] == "H1"
    assert (safety["subject"], safety["other"]) == ("shield", "plain")


def test_two_conditions_of_one_kind_are_each_judged_under_their_own_name() -> None:
    g09 = {"code": "hcsf_g09", "label": "HCSF (gamma 0.9)", "filter": "hcsf"}
    four = parse_conditions([*CONDITIONS, g09])
    recs = [
        _tested("robustness", "failures_per_min"),
        _tukey("robustness", "failures_per_min", "unassisted", diff=-0.7, p=0.0005),
        _record(metric="robustness", measure="failures_per_min", test="tukey", session=2,
                a="hcsf_g09", b="unassisted", diff=-0.1, p=0.6),
    ]  # fmt: skip
    v = evaluate(recs, four)
    safety = [x for x in v if x["claim"].startswith("HCSF improves safety")]
    assert [(x["hypothesis"], x["verdict"]) for x in safety] == [
        ("H1 (HCSF vs None)", "supported"),
        ("H1 (HCSF (gamma 0.9) vs None)", "not supported"),
    ]
    assert set(summary(v)) == {
        "H1 (HCSF vs None)",
        "H1 (HCSF (gamma 0.9) vs None)",
        "H2 (HCSF vs LRSF)",
        "H2 (HCSF (gamma 0.9) vs LRSF)",
    }


def test_without_a_kind_or_without_declared_kinds_the_claims_are_not_testable() -> None:
    recs = [
        _tested("agency", "likert"),
        _tukey("agency", "likert", "lrsf", diff=0.9, p=0.002),
    ]
    no_lrsf = parse_conditions([CONDITIONS[0], CONDITIONS[2]])
    v = evaluate(recs, no_lrsf)
    agency = _verdict(v, "HCSF improves agency")
    assert agency["verdict"] == "not testable" and "'lrsf'" in agency["evidence"]
    assert _verdict(v, "HCSF improves safety")["evidence"] == "no data for its measures"
    undeclared = evaluate(recs, inferred_conditions(["hcsf", "lrsf", "unassisted"]))
    assert {x["verdict"] for x in undeclared} == {"not testable"}
    assert "filter kinds" in undeclared[0]["evidence"]


def test_evidence_reads_as_words_with_p_to_three_decimals() -> None:
    recs = [
        _tested("agency", "likert"),
        _tukey("agency", "likert_change", "lrsf", diff=0.6, p=0.0243, session=None),
    ]
    v = evaluate(recs, PAPER)
    evidence = _verdict(v, "HCSF improves agency")["evidence"]
    assert evidence == "Agency score (change 1→2, p = .024*)"
    # The questionnaire's label of the metric names it (study.json's protocol.questionnaire).
    v = evaluate(recs, PAPER, MetricLabels({"agency": "Sense of control"}))
    evidence = _verdict(v, "HCSF improves agency")["evidence"]
    assert evidence == "Sense of control score (change 1→2, p = .024*)"

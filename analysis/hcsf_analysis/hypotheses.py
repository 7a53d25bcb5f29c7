"""Which of the paper's hypotheses the test records support.

H1: HCSF improves safety and satisfaction without compromising agency and comfort,
compared with no filter. H2: HCSF improves agency, comfort and satisfaction without
compromising robustness, compared with LRSF. A claim "improves" needs a significant
Tukey pair in HCSF's favour on one of its measures (session 2 or the session 1 → 2
change); "does not compromise" holds when no pair is significant against HCSF — which
is absence of evidence of harm, not a test of equivalence; the summary says so.

Which groups are "HCSF", "LRSF" and "no filter" is read from the study's conditions by
their filter kind (``hcsf``, ``lrsf``, ``none``), never by code. With one condition of each
kind a hypothesis is judged once, under its plain name (``H1``). With several conditions of
one kind (say HCSF at γ = 0.7 and at γ = 0.9) every claim is judged for every pairing of an
HCSF condition with a condition of the other kind, and each pairing is its own hypothesis,
named after the pair's labels (``H1 (HCSF vs None)``, ``H1 (HCSF γ 0.9 vs None)``). Without
a condition of a kind the claim needs (or when the export declares no kinds) it is "not
testable".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hcsf_analysis.conditions import Condition, Conditions
from hcsf_analysis.labels import MetricLabels, format_p, measure_label, upper_first

__all__ = ["CLAIMS", "SUBJECT_KIND", "Claim", "comparisons", "evaluate", "prose", "summary"]

SUBJECT_KIND = "hcsf"
"""The filter kind the hypotheses are about (the human-centred filter)."""

# measure → (metric, lower is better); Likert measures: higher is better
_LOWER = {
    "out_of_track_per_min",
    "collisions_per_min_near_opponent",
    "failures_per_min",
    "im_mean",
    "id_mean",
    "jerk_mean",
    "id_mean_intervened",
    "jerk_mean_intervened",
}


@dataclass(frozen=True)
class Claim:
    """One sentence of a hypothesis and the measures that speak to it."""

    hypothesis: str
    text: str
    other: str  # the filter kind HCSF is compared with: "none" or "lrsf"
    kind: str  # "improves" or "not_worse"
    measures: tuple[tuple[str, str], ...]  # (metric, measure); change scores end in _change


_SAFETY = (
    ("robustness", "failures_per_min"),
    ("robustness", "out_of_track_per_min"),
    ("robustness", "failures_per_min_change"),
)
_ROBUST = (
    *_SAFETY,
    ("robustness", "collisions_per_min_near_opponent"),
    ("robustness", "likert"),
    ("robustness", "likert_change"),
)


def _likert(metric: str) -> tuple[tuple[str, str], ...]:
    return ((metric, "likert"), (metric, "likert_change"))


CLAIMS: tuple[Claim, ...] = (
    Claim("H1", "HCSF improves safety compared with no filter", "none", "improves", _SAFETY),
    Claim(
        "H1",
        "HCSF improves satisfaction compared with no filter",
        "none",
        "improves",
        _likert("satisfaction"),
    ),
    Claim(
        "H1",
        "HCSF does not compromise agency compared with no filter",
        "none",
        "not_worse",
        _likert("agency"),
    ),
    Claim(
        "H1",
        "HCSF does not compromise comfort compared with no filter",
        "none",
        "not_worse",
        (*_likert("comfort"), ("comfort", "id_mean"), ("comfort", "jerk_mean")),
    ),
    Claim(
        "H2",
        "HCSF improves agency compared with LRSF",
        "lrsf",
        "improves",
        (*_likert("agency"), ("agency", "im_mean")),
    ),
    Claim(
        "H2",
        "HCSF improves comfort compared with LRSF",
        "lrsf",
        "improves",
        (
            *_likert("comfort"),
            ("comfort", "id_mean"),
            ("comfort", "jerk_mean"),
            ("comfort", "id_mean_intervened"),
            ("comfort", "jerk_mean_intervened"),
        ),
    ),
    Claim(
        "H2",
        "HCSF improves satisfaction compared with LRSF",
        "lrsf",
        "improves",
        _likert("satisfaction"),
    ),
    Claim(
        "H2", "HCSF does not compromise robustness compared with LRSF", "lrsf", "not_worse", _ROBUST
    ),
)


def _favours(rec: dict[str, Any], subject: str) -> bool:
    diff = rec["diff"] if rec["a"] == subject else -rec["diff"]
    base = rec["measure"].removesuffix("_change")
    return diff < 0 if base in _LOWER else diff > 0


def comparisons(conditions: Conditions, other_kind: str) -> list[tuple[Condition, Condition]]:
    """Every (HCSF condition, condition of ``other_kind``) pair, in protocol order."""
    return [
        (subject, other)
        for subject in conditions.of_kind(SUBJECT_KIND)
        for other in conditions.of_kind(other_kind)
    ]


def _untestable_because(conditions: Conditions, claim: Claim) -> str:
    if not conditions.declared:
        return "the export does not declare the conditions' filter kinds (study.json)"
    missing = SUBJECT_KIND if not conditions.of_kind(SUBJECT_KIND) else claim.other
    return f"no condition with filter kind {missing!r} in the study"


def _pairs(
    records: list[dict[str, Any]], claim: Claim, subject: str, other: str
) -> tuple[list[dict], bool]:
    """Tukey records ``subject`` vs ``other`` on the claim's measures, and whether any of
    its measures was tested at all (an ANOVA or mixed ANOVA record exists)."""
    wanted = set(claim.measures)
    tested = any(
        (r["metric"], r["measure"]) in wanted and r["test"] in ("anova", "mixed_anova")
        for r in records
    )
    pairs = [
        r
        for r in records
        if r["test"] == "tukey"
        and (r["metric"], r["measure"]) in wanted
        and {r["a"], r["b"]} == {subject, other}
        and r["session"] in (2, None)
    ]
    return pairs, tested


def _describe(rec: dict[str, Any], names: MetricLabels) -> str:
    where = "change 1→2" if rec["session"] is None else f"session {rec['session']}"
    what = upper_first(measure_label(rec["metric"], rec["measure"].removesuffix("_change"), names))
    return f"{what} ({where}, {format_p(rec['p'])}{rec['stars']})"


def _judge(
    records: list[dict[str, Any]], claim: Claim, subject: str, other: str, names: MetricLabels
) -> tuple[str, str]:
    """(verdict, evidence) of ``claim`` for the pair ``subject`` vs ``other``."""
    pairs, tested = _pairs(records, claim, subject, other)
    sig = [r for r in pairs if r["stars"]]
    good = [r for r in sig if _favours(r, subject)]
    bad = [r for r in sig if not _favours(r, subject)]
    if not tested:
        return "not testable", "no data for its measures"
    if claim.kind == "improves":
        return (
            "supported" if good else "not supported",
            "; ".join(_describe(r, names) for r in good) or "no significant difference",
        )
    if bad:
        return "not supported", "; ".join(_describe(r, names) for r in bad)
    return "supported", "no significant difference against HCSF (not a test of equivalence)"


def evaluate(
    records: list[dict[str, Any]], conditions: Conditions, names: MetricLabels | None = None
) -> list[dict[str, Any]]:
    """Verdict for each claim and pairing: ``supported``, ``not supported`` or ``not
    testable``, with the evidence (the significant Tukey pairs that decided it).

    Parameters
    ----------
    records : list of dict
        `hcsf_analysis.procedure` records.
    conditions : Conditions
        The study's conditions; HCSF, LRSF and no filter are found by their filter kind.
    names : MetricLabels, optional
        The questionnaire metrics' labels the evidence names them by (by default a
        readable form of each id).

    Returns
    -------
    list of dict
        hypothesis (``H1``, or ``H1 (<label> vs <label>)`` when a kind has several
        conditions), claim, verdict, evidence, subject and other (the pair's codes; None
        when the claim has no pair to judge).
    """
    names = names or MetricLabels()
    out = []
    for claim in CLAIMS:
        pairs = comparisons(conditions, claim.other)
        if not pairs:
            why = _untestable_because(conditions, claim)
            out.append(_verdict(claim.hypothesis, claim, "not testable", why, None, None))
            continue
        for subject, other in pairs:
            name = (
                claim.hypothesis
                if len(pairs) == 1
                else f"{claim.hypothesis} ({subject.label} vs {other.label})"
            )
            verdict, evidence = _judge(records, claim, subject.code, other.code, names)
            out.append(_verdict(name, claim, verdict, evidence, subject.code, other.code))
    return out


def _verdict(
    name: str, claim: Claim, verdict: str, evidence: str, subject: str | None, other: str | None
) -> dict[str, Any]:
    return {
        "hypothesis": name,
        "claim": claim.text,
        "verdict": verdict,
        "evidence": evidence,
        "subject": subject,
        "other": other,
    }


def summary(verdicts: list[dict[str, Any]]) -> dict[str, str]:
    """One verdict per hypothesis: supported when every claim is supported."""
    out = {}
    for h in sorted({v["hypothesis"] for v in verdicts}):
        claims = [v for v in verdicts if v["hypothesis"] == h]
        if any(v["verdict"] == "not testable" for v in claims):
            out[h] = "not fully testable with this export"
        elif all(v["verdict"] == "supported" for v in claims):
            out[h] = "supported"
        else:
            n = sum(v["verdict"] == "supported" for v in claims)
            out[h] = f"partly supported ({n} of {len(claims)} claims)"
    return out


_NAMES = {"H1": "H1 (HCSF against no filter)", "H2": "H2 (HCSF against LRSF)"}


def prose(verdicts: list[dict[str, Any]]) -> list[str]:
    """One short paragraph per hypothesis saying which of its claims the data support."""
    out = []
    for h, overall in summary(verdicts).items():
        claims = [v for v in verdicts if v["hypothesis"] == h]
        held = [v["claim"].removeprefix("HCSF ") for v in claims if v["verdict"] == "supported"]
        failed = [v for v in claims if v["verdict"] == "not supported"]
        untested = [
            v["claim"].removeprefix("HCSF ") for v in claims if v["verdict"] == "not testable"
        ]
        text = f"{_NAMES.get(h, h)} is {overall}."
        if held:
            text += " The data support that HCSF " + "; ".join(held) + "."
        if failed:
            text += (
                " They do not support that HCSF "
                + "; ".join(f"{v['claim'].removeprefix('HCSF ')} ({v['evidence']})" for v in failed)
                + "."
            )
        if untested:
            text += " Not testable with this export: " + "; ".join(untested) + "."
        out.append(text)
    return out

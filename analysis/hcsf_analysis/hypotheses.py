"""Which of the paper's hypotheses the test records support.

H1: HCSF improves safety and satisfaction without compromising agency and comfort,
compared with no filter. H2: HCSF improves agency, comfort and satisfaction without
compromising robustness, compared with LRSF. A claim "improves" needs a significant
Tukey pair in HCSF's favour on one of its measures (session 2 or the session 1 → 2
change); "does not compromise" holds when no pair is significant against HCSF — which
is absence of evidence of harm, not a test of equivalence; the summary says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["CLAIMS", "Claim", "evaluate"]

# measure → (metric, lower is better); Likert measures: higher is better
_LOWER = {
    "out_of_track_per_min",
    "collisions_per_min_3m",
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
    other: str
    kind: str  # "improves" or "not_worse"
    measures: tuple[tuple[str, str], ...]  # (metric, measure); change scores end in _change


_SAFETY = (
    ("robustness", "failures_per_min"),
    ("robustness", "out_of_track_per_min"),
    ("robustness", "failures_per_min_change"),
)
_ROBUST = (
    *_SAFETY,
    ("robustness", "collisions_per_min_3m"),
    ("robustness", "likert"),
    ("robustness", "likert_change"),
)


def _likert(metric: str) -> tuple[tuple[str, str], ...]:
    return ((metric, "likert"), (metric, "likert_change"))


CLAIMS: tuple[Claim, ...] = (
    Claim("H1", "HCSF improves safety compared with no filter", "unassisted", "improves", _SAFETY),
    Claim(
        "H1",
        "HCSF improves satisfaction compared with no filter",
        "unassisted",
        "improves",
        _likert("satisfaction"),
    ),
    Claim(
        "H1",
        "HCSF does not compromise agency compared with no filter",
        "unassisted",
        "not_worse",
        _likert("agency"),
    ),
    Claim(
        "H1",
        "HCSF does not compromise comfort compared with no filter",
        "unassisted",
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


def _favours_hcsf(rec: dict[str, Any]) -> bool:
    diff = rec["diff"] if rec["a"] == "hcsf" else -rec["diff"]
    base = rec["measure"].removesuffix("_change")
    return diff < 0 if base in _LOWER else diff > 0


def _pairs(records: list[dict[str, Any]], claim: Claim) -> tuple[list[dict], bool]:
    """Tukey records HCSF vs ``claim.other`` on the claim's measures, and whether any of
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
        and {r["a"], r["b"]} == {"hcsf", claim.other}
        and r["session"] in (2, None)
    ]
    return pairs, tested


def _describe(rec: dict[str, Any]) -> str:
    where = "change 1→2" if rec["session"] is None else f"session {rec['session']}"
    return f"{rec['metric']} {rec['measure']} ({where}, p = {rec['p']:.3g}{rec['stars']})"


def evaluate(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Verdict for each claim: ``supported``, ``not supported`` or ``not testable``, with
    the evidence (the significant Tukey pairs that decided it)."""
    out = []
    for claim in CLAIMS:
        pairs, tested = _pairs(records, claim)
        sig = [r for r in pairs if r["stars"]]
        good = [r for r in sig if _favours_hcsf(r)]
        bad = [r for r in sig if not _favours_hcsf(r)]
        if not tested:
            verdict, evidence = "not testable", "no data for its measures"
        elif claim.kind == "improves":
            verdict = "supported" if good else "not supported"
            evidence = "; ".join(map(_describe, good)) or "no significant difference"
        else:
            verdict = "not supported" if bad else "supported"
            evidence = (
                "; ".join(map(_describe, bad))
                if bad
                else "no significant difference against HCSF (not a test of equivalence)"
            )
        out.append(
            {
                "hypothesis": claim.hypothesis,
                "claim": claim.text,
                "verdict": verdict,
                "evidence": evidence,
            }
        )
    return out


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

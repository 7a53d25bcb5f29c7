"""Which of the paper's hypotheses the data support, and which test carried each verdict.

H1: HCSF improves safety and satisfaction without compromising agency and comfort,
compared with no filter. H2: HCSF improves agency, comfort and satisfaction without
compromising robustness, compared with LRSF. Each claim has pieces of evidence (a Likert
score in session 2, its session 1 → 2 change, a trajectory proxy), and each piece is judged
by two tests (`evidence_records`):

- **difference**: the paper's procedure for the pair (mixed ANOVA interaction → simple main
  effect in session 2 → Tukey HSD; one-way ANOVA → Tukey for change scores and
  single-session measures); its p is the largest p along that chain (the pair is
  significant only when every gate is), its direction the sign of the group means;
- **equivalence**: TOST (two one-sided Welch tests, `hcsf_analysis.stats.tost`) of the
  same values against the metric's margin in the protocol's metric table, with the
  1 − 2α (90%) CI.

The incident claims (safety, robustness) also have a **count piece** per incident measure
(``failures_per_min_count`` …, `COUNT`): the Poisson GEE of the count with exposure
(`hcsf_analysis.counts`), its difference the group × session Wald test then the pair's ratio
of rate ratios (session 2 / 1), its equivalence that ratio's TOST within 0.8–1.25.

Both kinds of p are Holm-adjusted together within the hypothesis' family (every test of
every claim of that hypothesis and pairing); a family of one test is not adjusted, and
says so. A piece, with the adjusted p-values at the procedure's level:

- "does not compromise": *supports* when the difference is significant in HCSF's favour, or
  (no significant difference) equivalence is shown; *contradicts* when the difference is
  significant against HCSF; else *inconclusive*;
- "improves": *supports* when the difference is significant in HCSF's favour;
  *contradicts* when it is significant against HCSF, or equivalence is shown (no
  difference as large as the margin); else *inconclusive*.

A piece whose measure does not exist under one of the pair's conditions (I.M. without a
filter: the metric table's ``filters``) is *not applicable*; one without data *not tested*.

The claim's verdict combines its tested pieces by one rule (`combine`): *supported* when
every one supports; *not supported* when at least one contradicts and none supports;
*mixed* when the pieces disagree (some support while others contradict or are
inconclusive); *inconclusive* when all are inconclusive; *not testable* when none was
tested. Non-significance alone never supports a claim.

Which groups are "HCSF", "LRSF" and "no filter" is read from the study's conditions by
their filter kind (``hcsf``, ``lrsf``, ``none``), never by code. With one condition of each
kind a hypothesis is judged once, under its plain name (``H1``). With several conditions of
one kind (say HCSF at γ = 0.7 and at γ = 0.9) every claim is judged for every pairing of an
HCSF condition with a condition of the other kind, and each pairing is its own hypothesis
(and family), named after the pair's labels (``H1 (HCSF vs None)``). Without a condition of
a kind the claim needs (or when the export declares no kinds) it is "not testable".
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from hcsf_analysis.conditions import Condition, Conditions
from hcsf_analysis.counts import EQUIVALENT_RATIO
from hcsf_analysis.labels import (
    CORE_METRICS,
    MetricLabels,
    format_p,
    measure_label,
    stars,
    upper_first,
)
from hcsf_analysis.metric_table import MetricTable, table_key
from hcsf_analysis.procedure import RECORD_KEYS, TRAJECTORY_REPEATED, ProcedureConfig
from hcsf_analysis.stats import cohen_d_ci, holm, tost

__all__ = [
    "CLAIMS",
    "COUNT",
    "SUBJECT_KIND",
    "VERDICTS",
    "Claim",
    "adjust_families",
    "combine",
    "comparisons",
    "evaluate",
    "evidence_records",
    "judge_piece",
    "piece_values",
    "prose",
    "summary",
]

SUBJECT_KIND = "hcsf"
"""The filter kind the hypotheses are about (the human-centred filter)."""

VERDICTS = ("supported", "not supported", "mixed", "inconclusive", "not testable")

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
    "intervention_frequency",
    "final_lap_time",
}
_REPEATED = {m.measure for m in TRAJECTORY_REPEATED}


@dataclass(frozen=True)
class Claim:
    """One sentence of a hypothesis and the measures that speak to it."""

    hypothesis: str
    text: str
    other: str  # the filter kind HCSF is compared with: "none" or "lrsf"
    kind: str  # "improves" or "not_worse"
    measures: tuple[tuple[str, str], ...]  # (metric, measure); change scores end in _change


COUNT = "_count"
"""The suffix of a piece judged on the count model (``failures_per_min_count``: the GEE of
the failures with exposure, `hcsf_analysis.counts`) beside the ANOVA of the rate."""

_SAFETY = (
    ("robustness", "failures_per_min"),
    ("robustness", "out_of_track_per_min"),
    ("robustness", "failures_per_min_change"),
    ("robustness", "failures_per_min" + COUNT),
    ("robustness", "out_of_track_per_min" + COUNT),
)
_ROBUST = (
    *_SAFETY,
    ("robustness", "collisions_per_min_near_opponent"),
    ("robustness", "collisions_per_min_near_opponent" + COUNT),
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


def _repeated(metric: str, measure: str) -> bool:
    base = measure.removesuffix("_change")
    return base in _REPEATED or (base == "likert" and metric in CORE_METRICS)


def piece_values(
    metrics: pd.DataFrame,
    likert: pd.DataFrame,
    metric: str,
    measure: str,
    cfg: ProcedureConfig | None = None,
) -> pd.DataFrame:
    """The per-participant values a piece compares (participant, group, value): the
    assisted session's value, or for a ``_change`` measure session 2 − session 1, over the
    participants complete in both sessions for a repeated measure (as the procedure)."""
    cfg = cfg or ProcedureConfig()
    base = measure.removesuffix("_change")
    if base == "likert":
        src = likert[likert["metric"] == metric] if not likert.empty else likert
        src = src.rename(columns={"score": "value"})
    elif not metrics.empty and base in metrics:
        src = metrics[["participant", "group", "session", base]].rename(columns={base: "value"})
    else:
        src = pd.DataFrame(columns=["participant", "group", "session", "value"])
    if src.empty:
        return pd.DataFrame(columns=["participant", "group", "value"])
    src = src.dropna(subset=["value", "group"])
    if not _repeated(metric, measure):
        rows = src[src["session"] == cfg.assisted_session]
        return rows[["participant", "group", "value"]].reset_index(drop=True)
    s1, s2 = cfg.sessions
    wide = src[src["session"].isin([s1, s2])].pivot_table(
        index=["participant", "group"], columns="session", values="value", aggfunc="mean"
    )
    wide = wide.reindex(columns=[s1, s2]).dropna()
    value = wide[s2] - wide[s1] if measure.endswith("_change") else wide[s2]
    return value.rename("value").reset_index()


PairValues = Callable[[str, str, str, str], tuple[np.ndarray, np.ndarray]]
"""(metric, measure, subject, other) → the two groups' piece values (`piece_values`'s
values of each), for a caller that holds them as arrays (`hcsf power`'s studies)."""


def _pair_values(
    metrics: pd.DataFrame,
    likert: pd.DataFrame,
    metric: str,
    measure: str,
    subject: str,
    other: str,
    cfg: ProcedureConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """The subject's and the other group's values of a piece, from the frames."""
    values = piece_values(metrics, likert, metric, measure, cfg)
    x = values.loc[values["group"] == subject, "value"].to_numpy(float)
    y = values.loc[values["group"] == other, "value"].to_numpy(float)
    return x, y


def _find(records: list[dict[str, Any]], **keys: Any) -> dict[str, Any] | None:
    return next((r for r in records if all(r.get(k) == v for k, v in keys.items())), None)


def _pair(records: list[dict[str, Any]], pair: set[str], **keys: Any) -> dict[str, Any] | None:
    return next(
        (
            r
            for r in records
            if r["test"] == "tukey"
            and {r["a"], r["b"]} == pair
            and all(r.get(k) == v for k, v in keys.items())
        ),
        None,
    )


def _gated(
    records: list[dict[str, Any]],
    metric: str,
    measure: str,
    pair: set[str],
    cfg: ProcedureConfig,
) -> tuple[list[tuple[str, float]], dict[str, Any] | None] | None:
    """The chain of gates the paper's procedure passes to reach the pair's Tukey test, as
    (test, p), and the Tukey record (None when a gate closed); None when never tested."""
    chain: list[tuple[str, float]] = []
    same = {"metric": metric, "measure": measure}
    if measure.endswith("_change") or not _repeated(metric, measure):
        session = None if measure.endswith("_change") else cfg.assisted_session
        anova = _find(records, test="anova", session=session, **same)
        if anova is None:
            return None
        chain.append(("one-way ANOVA", anova["p"]))
        if anova["p"] >= cfg.level:
            return chain, None
        return chain, _pair(records, pair, session=session, **same)
    s2 = cfg.sessions[1]
    inter = _find(records, test="mixed_anova", effect="interaction", **same)
    if inter is None or "sessions" in inter:
        return None
    chain.append(("group × session interaction", inter["p"]))
    if not inter["p"] < cfg.level:
        return chain, None
    sme = _find(records, test="sme", session=s2, **same)
    if sme is None:
        return chain, None
    chain.append((f"simple main effect in session {s2}", sme["p"]))
    if not sme["p"] < cfg.level:
        return chain, None
    return chain, _pair(records, pair, session=s2, **same)


def _base(measure: str) -> str:
    """The measure a piece is about: ``failures_per_min`` for ``failures_per_min_change``
    and ``failures_per_min_count``."""
    return measure.removesuffix("_change").removesuffix(COUNT)


def _count_piece(
    records: list[dict[str, Any]],
    metric: str,
    measure: str,
    subject: str,
    other: str,
    cfg: ProcedureConfig,
) -> list[dict[str, Any]]:
    """The difference and TOST records of a count-model piece: the Poisson GEE's group ×
    session Wald test as the gate, then the pair's ratio of rate ratios (session 2 / 1 of
    the subject over the other's; log scale), and its TOST against ±log
    `hcsf_analysis.counts.EQUIVALENT_RATIO`. Empty when no model was fitted."""
    sessions = list(cfg.sessions)
    fit = _find(records, test="gee_poisson", metric=metric, measure=_base(measure),
                sessions=sessions)  # fmt: skip
    if fit is None or fit.get("note") or not fit.get("pairs"):
        return []
    pair = next((q for q in fit["pairs"] if {q["a"], q["b"]} == {subject, other}), None)
    if pair is None:
        return []
    sign = 1.0 if pair["a"] == subject else -1.0
    est, lo, hi = sign * pair["log_ratio"], sign * pair["ci"][0], sign * pair["ci"][1]
    chain = [("GEE Wald χ² of group × session", fit["p"])]
    if fit["p"] < cfg.level:
        chain.append(("GEE rate-ratio contrast", pair["p"]))
    common = {
        **dict.fromkeys(RECORD_KEYS),
        "metric": metric,
        "measure": measure,
        "session": None,
        "sessions": sessions,
        "a": subject,
        "b": other,
        "diff": est,
        "ratio": float(np.exp(est)),
        "n": fit["n"],
        "lower_is_better": True,
    }
    difference = {
        **common,
        "test": "difference",
        "p": max(p for _, p in chain),
        "chain": [{"test": t, "p": p} for t, p in chain],
        "ci": None,
    }
    equivalence = {
        **common,
        "test": "tost",
        "p": pair["tost_p"],
        "margin": pair["margin"],
        "unit": "log rate ratio",
        "ci": [lo, hi] if sign > 0 else [hi, lo],
        "ci_level": 1 - 2 * 0.05,
    }
    return [difference, equivalence]


def _piece(
    records: list[dict[str, Any]],
    metrics: pd.DataFrame,
    likert: pd.DataFrame,
    metric: str,
    measure: str,
    subject: str,
    other: str,
    table: MetricTable,
    cfg: ProcedureConfig,
    arrays: PairValues | None = None,
) -> list[dict[str, Any]]:
    """The difference and TOST records of one piece (empty when it was never tested)."""
    if measure.endswith(COUNT):
        return _count_piece(records, metric, measure, subject, other, cfg)
    gate = _gated(records, metric, measure, {subject, other}, cfg)
    if gate is None:
        return []
    chain, tukey = gate
    if arrays is None:
        x, y = _pair_values(metrics, likert, metric, measure, subject, other, cfg)
    else:
        x, y = arrays(metric, measure, subject, other)
    if not len(x) or not len(y):
        return []  # one of the pair has no values: the piece is not tested
    rule = table.rule(table_key(metric, measure))
    eq = tost(x, y, rule.margin, table.equivalence_alpha)
    session = None if measure.endswith("_change") else cfg.assisted_session
    if tukey is not None:
        chain = [*chain, ("Tukey HSD", tukey["p"])]
    ps = [p for _, p in chain]
    # The largest p along the chain; NaN when a step has none, or when every gate opened
    # but the pair has no Tukey test (then the pair itself was never tested).
    missing = any(p is None or np.isnan(p) for p in ps)
    untested = not missing and tukey is None and all(p < cfg.level for p in ps)
    p_diff = np.nan if missing or untested else max(ps)
    d_ci = cohen_d_ci(eq["d"], eq["n_a"], eq["n_b"])
    common = {
        **dict.fromkeys(RECORD_KEYS),
        "metric": metric,
        "measure": measure,
        "session": session,
        "a": subject,
        "b": other,
        "diff": eq["diff"],
        "d": eq["d"],
        "d_ci": list(d_ci),
        "n": eq["n_a"] + eq["n_b"],
        "n_a": eq["n_a"],
        "n_b": eq["n_b"],
        "lower_is_better": _base(measure) in _LOWER,
    }
    difference = {
        **common,
        "test": "difference",
        "p": p_diff,
        "chain": [{"test": t, "p": p} for t, p in chain],
        "ci": [tukey["ci"][0], tukey["ci"][1]] if tukey else None,
    }
    if tukey is not None and tukey["a"] != subject:
        difference["ci"] = [-tukey["ci"][1], -tukey["ci"][0]]
    equivalence = {
        **common,
        "test": "tost",
        "p": eq["p"],
        "df2": eq["df"],
        "margin": rule.margin,
        "unit": rule.unit,
        "ci": [eq["ci_low"], eq["ci_high"]],
        "ci_level": 1 - 2 * table.equivalence_alpha,
    }
    return [difference, equivalence]


def _not_applicable(
    table: MetricTable, conditions: Conditions, metric: str, measure: str, other: Condition
) -> bool:
    return conditions.declared and other.kind not in table.rule(table_key(metric, measure)).filters


def evidence_records(
    records: list[dict[str, Any]],
    metrics: pd.DataFrame,
    likert: pd.DataFrame,
    conditions: Conditions,
    table: MetricTable | None = None,
    cfg: ProcedureConfig | None = None,
    notes: list[str] | None = None,
    arrays: PairValues | None = None,
) -> list[dict[str, Any]]:
    """One difference and one TOST record per piece of every claim and pairing, with its
    ``family`` (the hypothesis), ``family_size`` and Holm-adjusted ``p_holm``.

    Parameters
    ----------
    records : list of dict
        `hcsf_analysis.procedure` records (the gates of the difference tests).
    metrics, likert : DataFrame
        The session metrics and Likert scores the procedure ran on (the TOST's values).
    conditions : Conditions
    table : MetricTable, optional
        Margins and the conditions each metric exists under (default: the documented one).
    cfg : ProcedureConfig, optional
    notes : list of str, optional
        Receives a line for each family that holds a single test (not adjusted).
    arrays : PairValues, optional
        The pieces' values from elsewhere than ``metrics`` and ``likert`` (which it then
        replaces): the same values, held as arrays (`hcsf_analysis.power.fast`).
    """
    table = table or MetricTable()
    cfg = cfg or ProcedureConfig()
    notes = notes if notes is not None else []
    out: list[dict[str, Any]] = []
    for claim in CLAIMS:
        pairs = comparisons(conditions, claim.other)
        for subject, other in pairs:
            family = _family(claim, subject, other, len(pairs))
            for metric, measure in claim.measures:
                if _not_applicable(table, conditions, metric, measure, other):
                    continue
                found = _piece(records, metrics, likert, metric, measure, subject.code,
                               other.code, table, cfg, arrays)  # fmt: skip
                for rec in found:
                    rec.update({"family": family, "claim": claim.text})
                out += found
    return adjust_families(out, notes)


def adjust_families(
    records: list[dict[str, Any]], notes: list[str] | None = None
) -> list[dict[str, Any]]:
    """Holm within each ``family``: ``p_holm``, ``family_size`` (the tests with a p) and
    ``stars`` (of the adjusted p) set on every record; a family of a single test keeps its
    p unadjusted and is noted as such."""
    notes = notes if notes is not None else []
    for family in dict.fromkeys(r["family"] for r in records):
        members = [r for r in records if r["family"] == family]
        adjusted = holm([np.nan if r["p"] is None else r["p"] for r in members])
        size = int(np.isfinite(adjusted).sum())
        for r, p in zip(members, adjusted, strict=True):
            r["p_holm"] = float(p)
            r["family_size"] = size
            r["stars"] = stars(float(p))
        if size == 1:
            notes.append(f"{family}: a family of a single test, reported without adjustment.")
    return records


def _family(claim: Claim, subject: Condition, other: Condition, n_pairs: int) -> str:
    if n_pairs == 1:
        return claim.hypothesis
    return f"{claim.hypothesis} ({subject.label} vs {other.label})"


def _favours(rec: dict[str, Any]) -> bool:
    return rec["diff"] < 0 if rec["lower_is_better"] else rec["diff"] > 0


def judge_piece(
    kind: str, difference: dict[str, Any], equivalence: dict[str, Any], level: float = 0.05
) -> tuple[str, str]:
    """(verdict, the test that carried it) of one piece, from its Holm-adjusted p-values:
    ``supports``, ``contradicts`` or ``inconclusive`` (rules in the module docstring)."""
    sig = difference["p_holm"] < level
    equivalent = bool(equivalence["p_holm"] < level)
    if sig and _favours(difference):
        return "supports", "difference"
    if sig:
        return "contradicts", "difference"
    if equivalent:
        return ("supports" if kind == "not_worse" else "contradicts"), "tost"
    return "inconclusive", "neither"


def combine(pieces: Sequence[str]) -> str:
    """A claim's verdict from its pieces' verdicts (``supports``, ``contradicts``,
    ``inconclusive``; others are ignored): the one rule of the module docstring.

    Examples
    --------
    >>> combine(["supports", "supports"]), combine(["supports", "inconclusive"])
    ('supported', 'mixed')
    >>> combine(["contradicts", "inconclusive"]), combine(["not applicable"])
    ('not supported', 'not testable')
    """
    tested = [p for p in pieces if p in ("supports", "contradicts", "inconclusive")]
    if not tested:
        return "not testable"
    if all(p == "supports" for p in tested):
        return "supported"
    if "supports" in tested:
        return "mixed"
    if "contradicts" in tested:
        return "not supported"
    return "inconclusive"


def _what(rec: dict[str, Any], names: MetricLabels) -> str:
    where = "change 1→2" if rec["session"] is None else f"session {rec['session']}"
    label = measure_label(rec["metric"], rec["measure"].removesuffix("_change"), names)
    return f"{upper_first(label)} ({where})"


def _number(x: float) -> str:
    return f"{x:.3g}".replace("-", "−")


def _carried(verdict: str, by: str, diff: dict[str, Any], eq: dict[str, Any]) -> str:
    """The test that carried a piece's verdict, in words with its adjusted p."""
    p_diff, p_eq = format_p(diff["p_holm"]), format_p(eq["p_holm"])
    if by == "difference":
        test = diff["chain"][-1]["test"]
        side = "in HCSF's favour" if verdict == "supports" else "against HCSF"
        if diff["measure"].endswith(COUNT):
            side += f" (ratio of rate ratios {_number(diff['ratio'])})"
        return f"{test} {side}, Holm {p_diff}{diff['stars']}"
    ci = eq["ci"]
    if ci is None or ci[0] is None or not np.isfinite(ci[0]):
        tost_text = "TOST not computable (no spread in the values)"
        return f"neither: difference Holm {p_diff}; {tost_text}"
    interval = f"{round(eq['ci_level'] * 100)}% CI [{_number(ci[0])}, {_number(ci[1])}]"
    margin = f"±{eq['margin']:g} {eq['unit']}"
    if eq["measure"].endswith(COUNT):  # the log ratio of rate ratios, shown as ratios
        ratios = f"[{_number(np.exp(ci[0]))}, {_number(np.exp(ci[1]))}]"
        interval = f"{round(eq['ci_level'] * 100)}% CI of the ratio of rate ratios {ratios}"
        margin = f"rate ratio within {1 / EQUIVALENT_RATIO:g}–{EQUIVALENT_RATIO:g}"
    if by == "tost":
        return f"TOST {margin}: equivalent, Holm {p_eq}, {interval}"
    return f"neither: difference Holm {p_diff}; TOST {margin} Holm {p_eq}, {interval}"


def _judge(
    evidence: list[dict[str, Any]],
    claim: Claim,
    subject: Condition,
    other: Condition,
    table: MetricTable,
    conditions: Conditions,
    names: MetricLabels,
    level: float,
) -> tuple[str, list[dict[str, Any]]]:
    pieces = []
    for metric, measure in claim.measures:
        label = upper_first(measure_label(metric, measure, names))
        if _not_applicable(table, conditions, metric, measure, other):
            why = f"not applicable: {label} exists only under a filter"
            pieces.append({"metric": metric, "measure": measure, "verdict": "not applicable",
                           "carried_by": why, "text": why})  # fmt: skip
            continue
        mine = [
            r
            for r in evidence
            if r["metric"] == metric
            and r["measure"] == measure
            and r["claim"] == claim.text
            and (r["a"], r["b"]) == (subject.code, other.code)
        ]
        diff = next((r for r in mine if r["test"] == "difference"), None)
        eq = next((r for r in mine if r["test"] == "tost"), None)
        if diff is None or eq is None:
            pieces.append({"metric": metric, "measure": measure, "verdict": "not tested",
                           "carried_by": "no data", "text": f"{label}: no data"})  # fmt: skip
            continue
        verdict, by = judge_piece(claim.kind, diff, eq, level)
        carried = _carried(verdict, by, diff, eq)
        pieces.append(
            {
                "metric": metric,
                "measure": measure,
                "verdict": verdict,
                "test": by,
                "carried_by": carried,
                "text": f"{_what(diff, names)}: {verdict} — {carried}",
            }
        )
    return combine([p["verdict"] for p in pieces]), pieces


def evaluate(
    evidence: list[dict[str, Any]],
    conditions: Conditions,
    names: MetricLabels | None = None,
    table: MetricTable | None = None,
    level: float = 0.05,
) -> list[dict[str, Any]]:
    """Verdict for each claim and pairing, with every piece and the test that carried it.

    Parameters
    ----------
    evidence : list of dict
        `evidence_records` output (procedure records are ignored).
    conditions : Conditions
        The study's conditions; HCSF, LRSF and no filter are found by their filter kind.
    names : MetricLabels, optional
        The questionnaire metrics' labels the evidence names them by.
    table : MetricTable, optional
        Which conditions each metric exists under (the pieces not applicable).
    level : float
        The level the Holm-adjusted p-values are compared with.

    Returns
    -------
    list of dict
        hypothesis (``H1``, or ``H1 (<label> vs <label>)`` when a kind has several
        conditions), claim, kind, verdict (one of `VERDICTS`), pieces (metric, measure,
        verdict, carried_by, text), evidence (the pieces in one line), carried_by (the
        tests of the pieces that decided the verdict), subject and other.
    """
    names = names or MetricLabels()
    table = table or MetricTable()
    evidence = [r for r in evidence if r.get("test") in ("difference", "tost")]
    out = []
    for claim in CLAIMS:
        pairs = comparisons(conditions, claim.other)
        if not pairs:
            why = _untestable_because(conditions, claim)
            out.append(_verdict(claim.hypothesis, claim, "not testable", [], why, None, None))
            continue
        for subject, other in pairs:
            name = _family(claim, subject, other, len(pairs))
            verdict, pieces = _judge(
                evidence, claim, subject, other, table, conditions, names, level
            )
            text = "; ".join(p["text"] for p in pieces)
            if verdict == "not testable":
                text = "no data for its measures"
            out.append(_verdict(name, claim, verdict, pieces, text, subject.code, other.code))
    return out


def _verdict(
    name: str,
    claim: Claim,
    verdict: str,
    pieces: list[dict[str, Any]],
    evidence: str,
    subject: str | None,
    other: str | None,
) -> dict[str, Any]:
    deciding = [p for p in pieces if p["verdict"] in ("supports", "contradicts", "inconclusive")]
    return {
        "hypothesis": name,
        "claim": claim.text,
        "kind": claim.kind,
        "verdict": verdict,
        "pieces": pieces,
        "evidence": evidence,
        "carried_by": "; ".join(p["text"] for p in deciding) or evidence,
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

        def listed(verdict: str, claims: list[dict[str, Any]] = claims) -> list[str]:
            return [v["claim"].removeprefix("HCSF ") for v in claims if v["verdict"] == verdict]

        text = f"{_NAMES.get(h, h)} is {overall}."
        if held := listed("supported"):
            text += " The data support that HCSF " + "; ".join(held) + "."
        if failed := listed("not supported"):
            text += " They do not support that HCSF " + "; ".join(failed) + "."
        if mixed := listed("mixed"):
            text += " The evidence is mixed on whether HCSF " + "; ".join(mixed) + "."
        if open_ := listed("inconclusive"):
            text += (
                " Inconclusive (neither a difference nor equivalence shown): "
                + "; ".join(open_)
                + "."
            )
        if untested := listed("not testable"):
            text += " Not testable with this export: " + "; ".join(untested) + "."
        out.append(text)
    return out

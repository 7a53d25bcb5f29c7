"""The paper's testing procedure (section VI-D) turned into flat result records.

Repeated measures (sessions 1 and 2): mixed ANOVA → if the interaction is significant,
simple main effects per session → Tukey HSD where a simple main effect is significant;
the same for the session 1 → 2 change scores (one-way ANOVA → Tukey). Single-session
measures: one-way ANOVA → Tukey. The over-reliance check (section VI-C): the trajectory
measures of sessions 1 and 3 (both unassisted) through the same repeated-measures procedure,
under the metric `RELIANCE_METRIC` with ``sessions`` [1, 3] in each record. Every record has the keys of `RECORD_KEYS`. ``order`` is the
study's condition codes in protocol order (``StudyData.conditions.codes``): Tukey pairs are
(a, b) with a before b; without it the codes are sorted.

``scope`` (the protocol's metric table, `hcsf_analysis.metric_table.MetricTable.scope`)
names the conditions a measure compares when it exists only under some filters: I.M. is
zero by construction without a filter, so its ANOVA and Tukey pairs take the filter
conditions only, and its records list them under ``groups``. A measure that gives no test
is noted with the cause (which session has no values, or how few groups have data).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd

from hcsf_analysis.labels import (
    CORE_METRICS,
    FILTER_METRICS,
    MetricLabels,
    measure_label,
    stars,
    upper_first,
)
from hcsf_analysis.stats import (
    assumption_checks,
    cohen_d_ci,
    cronbach_alpha,
    cronbach_alpha_clustered,
    mixed_anova,
    one_way_anova,
    simple_main_effects,
    tukey_hsd,
)

__all__ = [
    "RECORD_KEYS",
    "RELIANCE_METRIC",
    "TRAJECTORY_REPEATED",
    "TRAJECTORY_SINGLE",
    "Measure",
    "ProcedureConfig",
    "assumption_note",
    "cronbach_records",
    "reliance_tests",
    "repeated_tests",
    "run_procedure",
    "single_session_tests",
    "skill_tests",
]

RECORD_KEYS: tuple[str, ...] = (
    "metric",
    "measure",
    "test",
    "effect",
    "session",
    "a",
    "b",
    "df1",
    "df2",
    "F",
    "p",
    "np2",
    "diff",
    "alpha",
    "ci",
    "ss_type",
    "n",
    "stars",
)


RELIANCE_METRIC = "over_reliance"
"""The metric of the session 1 vs session 3 records (the paper's over-reliance check)."""


@dataclass(frozen=True)
class Measure:
    """A variable the paper tests: which metric it speaks to and which way is better."""

    metric: str
    measure: str
    label: str
    lower_is_better: bool


TRAJECTORY_REPEATED: tuple[Measure, ...] = (
    Measure("robustness", "out_of_track_per_min", "Out-of-track incidents per minute", True),
    Measure(
        "robustness", "collisions_per_min_near_opponent", "Collisions per minute (< 3 m)", True
    ),
    Measure("robustness", "failures_per_min", "Failures per minute", True),
    Measure("performance", "final_lap_time", "Final lap time (s)", True),
)

TRAJECTORY_SINGLE: tuple[Measure, ...] = (
    Measure("agency", "im_mean", "Average I.M.", True),
    Measure("agency", "intervention_frequency", "Intervention frequency", True),
    Measure("comfort", "id_mean", "Average I.D. (all steps)", True),
    Measure("comfort", "id_mean_intervened", "Average I.D. (intervened steps)", True),
    Measure("comfort", "jerk_mean", "Average jerk (all steps)", True),
    Measure("comfort", "jerk_mean_intervened", "Average jerk (intervened steps)", True),
)


@dataclass(frozen=True)
class ProcedureConfig:
    """Settings of the testing procedure.

    Attributes
    ----------
    level : float
        Significance level that gates the follow-up tests (paper: .05).
    ss_type : int
        Sums of squares of the mixed ANOVA: 3 (default, SPSS/JASP/afex) or 2 (pingouin).
    sessions : tuple of int
        The two sessions of the repeated-measures analyses (paper: 1 and 2).
    assisted_session : int
        The session of single-session measures (paper: 2).
    reliance_sessions : tuple of int or None
        The two unassisted sessions of the over-reliance check (paper: 1 and 3); None
        skips it.
    bootstrap_replicates, bootstrap_seed : int
        The participant-clustered bootstrap of the pooled Cronbach's alpha (2000, seed 0).
    count_models : bool
        Also model the incident measures as counts with exposure (`hcsf_analysis.counts`).
    assumption_checks : bool
        Add the normality and equal-variance checks to the ANOVA records (False: the
        verdicts alone, as `hcsf power` runs thousands of studies; no test changes).
    """

    level: float = 0.05
    ss_type: int = 3
    sessions: tuple[int, int] = (1, 2)
    assisted_session: int = 2
    reliance_sessions: tuple[int, int] | None = (1, 3)
    bootstrap_replicates: int = 2000
    bootstrap_seed: int = 0
    count_models: bool = True
    assumption_checks: bool = True


def _record(**fields: Any) -> dict[str, Any]:
    rec = dict.fromkeys(RECORD_KEYS)
    rec.update(fields)
    for key in ("df1", "df2", "n", "ss_type", "session"):
        if rec[key] is not None and not (isinstance(rec[key], float) and np.isnan(rec[key])):
            rec[key] = int(rec[key])
    for key in ("F", "p", "np2", "diff", "alpha"):
        if rec[key] is not None:
            rec[key] = float(rec[key])
    rec["stars"] = stars(rec["p"])
    return rec


def _checks(values: pd.Series, groups: pd.Series, run: bool = True) -> dict[str, float]:
    """The ANOVA's residual normality and equal-variance checks, as record fields (none
    when ``run`` is False)."""
    if not run:
        return {}
    c = assumption_checks(values, groups)
    return {"normality_p": c["normality_p"], "variance_p": c["variance_p"]}


def _checked_where(r: dict[str, Any]) -> str:
    """Which test of a measure a record is, for the assumptions note."""
    prefix = "over-reliance, " if r["metric"] == RELIANCE_METRIC else ""
    if r["measure"].endswith("_change"):
        return prefix + "change"
    if r["test"] == "mixed_anova":
        return prefix + ("subject means" if r["effect"] == "group" else "session differences")
    return prefix + ("" if r["session"] is None else f"session {r['session']}")


def assumption_note(records: list[dict[str, Any]], names: MetricLabels | None = None) -> str | None:
    """One note naming the ANOVAs whose residuals look non-normal (Shapiro–Wilk p < .05) or
    whose group variances differ (Brown–Forsythe p < .05): a note, not a gate. A mixed
    ANOVA is checked on the subject means (its group effect) and on the session
    differences (its session and interaction effects)."""
    names = names or MetricLabels()

    def flagged(key: str) -> list[str]:
        out = []
        for r in records:
            p = r.get(key)
            if r["test"] not in ("anova", "mixed_anova", "sme") or r.get("effect") == "session":
                continue
            if p is not None and p < 0.05:
                what = upper_first(measure_label(r["metric"], r["measure"], names))
                where = _checked_where(r)
                out.append(f"{what} ({where})" if where else what)
        return list(dict.fromkeys(out))

    normal, variance = flagged("normality_p"), flagged("variance_p")
    if not normal and not variance:
        return None
    parts = []
    if normal:
        parts.append("residuals not normal (Shapiro–Wilk p < .05): " + "; ".join(normal))
    if variance:
        parts.append("group variances unequal (Brown–Forsythe p < .05): " + "; ".join(variance))
    return (
        "ANOVA assumptions, checked as a note and not a gate (the tests stand as run): "
        + "; and ".join(parts)
        + "."
    )


def _usable(values: pd.Series, groups: pd.Series) -> bool:
    """At least two groups with data and one residual degree of freedom."""
    ok = values.notna()
    k = groups[ok].nunique()
    return k >= 2 and int(ok.sum()) - k >= 1


def _tukey_records(
    values: pd.Series,
    groups: pd.Series,
    metric: str,
    measure: str,
    session: int | None,
    order: Sequence[str] | None,
) -> list[dict[str, Any]]:
    table = tukey_hsd(values, groups, order=None if order is None else tuple(order))
    return [
        _record(
            metric=metric,
            measure=measure,
            test="tukey",
            session=session,
            a=row.a,
            b=row.b,
            df1=None,
            df2=row.df,
            p=row.p,
            diff=row.diff,
            n=int(values.notna().sum()),
            mean_a=float(row.mean_a),
            mean_b=float(row.mean_b),
            q=float(row.q),
            k=int(row.k),
            d=float(row.d),
            d_ci=list(cohen_d_ci(float(row.d), int(row.n_a), int(row.n_b))),
            n_a=int(row.n_a),
            n_b=int(row.n_b),
            ci=[float(row.ci_low), float(row.ci_high)],
        )
        for row in table.itertuples(index=False)
    ]


def _anova_then_tukey(
    values: pd.Series,
    groups: pd.Series,
    metric: str,
    measure: str,
    session: int | None,
    level: float,
    order: Sequence[str] | None,
    checks: bool = True,
) -> list[dict[str, Any]]:
    if not _usable(values, groups):
        return []
    r = one_way_anova(values, groups)
    recs = [
        _record(
            metric=metric,
            measure=measure,
            test="anova",
            session=session,
            df1=r["df1"],
            df2=r["df2"],
            F=r["F"],
            p=r["p"],
            np2=r["np2"],
            n=r["n"],
            **_checks(values, groups, checks),
        )
    ]
    if r["p"] < level:
        recs += _tukey_records(values, groups, metric, measure, session, order)
    return recs


def repeated_tests(
    long: pd.DataFrame,
    metric: str,
    measure: str,
    cfg: ProcedureConfig | None = None,
    order: Sequence[str] | None = None,
) -> list[dict[str, Any]]:
    """The paper's procedure for a measure taken in sessions 1 and 2.

    Parameters
    ----------
    long : DataFrame
        participant, group, session and a ``value`` column (other sessions ignored).
    metric, measure : str
        Names carried into the records; change scores get ``measure + "_change"``.
    cfg : ProcedureConfig, optional
    order : sequence of str, optional
        Condition codes in protocol order (the order of Tukey pairs).

    Returns
    -------
    list of dict
        mixed_anova (3 effects), then sme and tukey records when the interaction is
        significant, then the change-score anova (and tukey when significant).
    """
    cfg = cfg or ProcedureConfig()
    s1, s2 = cfg.sessions
    data = long[long["session"].isin([s1, s2])].dropna(subset=["value", "group"])
    wide = data.groupby(["participant", "group", "session"])["value"].mean().unstack("session")
    wide = wide.reindex(columns=[s1, s2]).dropna().reset_index()
    wide.columns.name = None
    if not _usable(wide[s2], wide["group"]):
        return []
    complete = data[data["participant"].isin(wide["participant"])]
    table = mixed_anova(complete, "value", "session", "participant", "group", cfg.ss_type)
    # The group effect is the ANOVA of the subject means, session and interaction that of
    # the differences (Type III from difference scores): their assumptions are checked there.
    run = cfg.assumption_checks
    checks = {
        "group": _checks((wide[s1] + wide[s2]) / 2, wide["group"], run),
        "session": _checks(wide[s2] - wide[s1], wide["group"], run),
        "interaction": _checks(wide[s2] - wide[s1], wide["group"], run),
    }
    recs = [
        _record(
            metric=metric,
            measure=measure,
            test="mixed_anova",
            effect=row.effect,
            df1=row.df1,
            df2=row.df2,
            F=row.F,
            p=row.p,
            np2=row.np2,
            ss_type=cfg.ss_type,
            n=row.n,
            **checks[row.effect],
        )
        for row in table.itertuples(index=False)
    ]
    interaction = table.set_index("effect").loc["interaction", "p"]
    if interaction < cfg.level:
        sme = simple_main_effects(complete, "value", "session", "participant", "group")
        for row in sme.itertuples(index=False):
            recs.append(
                _record(
                    metric=metric,
                    measure=measure,
                    test="sme",
                    session=row.session,
                    df1=row.df1,
                    df2=row.df2,
                    F=row.F,
                    p=row.p,
                    np2=row.np2,
                    n=row.n,
                    **_checks(wide[row.session], wide["group"], run),
                )
            )
            if row.p < cfg.level:
                recs += _tukey_records(
                    wide[row.session], wide["group"], metric, measure, row.session, order
                )
    change = wide[s2] - wide[s1]
    recs += _anova_then_tukey(
        change, wide["group"], metric, f"{measure}_change", None, cfg.level, order, run
    )
    return recs


def single_session_tests(
    frame: pd.DataFrame,
    metric: str,
    measure: str,
    session: int,
    cfg: ProcedureConfig | None = None,
    order: Sequence[str] | None = None,
) -> list[dict[str, Any]]:
    """One-way ANOVA across groups in one session, then Tukey HSD when significant."""
    cfg = cfg or ProcedureConfig()
    data = frame[frame["session"] == session].dropna(subset=["value", "group"])
    return _anova_then_tukey(
        data["value"],
        data["group"],
        metric,
        measure,
        session,
        cfg.level,
        order,
        cfg.assumption_checks,
    )


def skill_tests(
    participants: pd.DataFrame, order: Sequence[str] | None = None
) -> list[dict[str, Any]]:
    """One-way ANOVA of self-reported skill and every Tukey pair (the paper reports all)."""
    p = participants.dropna(subset=["skill"])
    if p.empty or not _usable(p["skill"].astype(float), p["group"]):
        return []
    r = one_way_anova(p["skill"].astype(float), p["group"])
    recs = [
        _record(
            metric="skill",
            measure="skill",
            test="anova",
            df1=r["df1"],
            df2=r["df2"],
            F=r["F"],
            p=r["p"],
            np2=r["np2"],
            n=r["n"],
        )
    ]
    return recs + _tukey_records(
        p["skill"].astype(float), p["group"], "skill", "skill", None, order
    )


def cronbach_records(
    items: pd.DataFrame, cfg: ProcedureConfig | None = None
) -> list[dict[str, Any]]:
    """Cronbach's alpha of each metric's two statements, per session and pooled.

    Per session the rows are independent (one per participant): Feldt's interval. Pooled
    over the sessions the same people answer several times, so the pooled interval is a
    participant-clustered percentile bootstrap (`cronbach_alpha_clustered`, seeded by
    ``cfg``); the record says which (``ci_method``). ``items`` is
    `hcsf_analysis.metrics.likert_items` output (negated already reversed); a pooled record
    (``session`` None, ``sessions`` listed) is written only for a metric asked in several
    sessions.
    """
    cfg = cfg or ProcedureConfig()
    recs = []
    cols = ["affirmative", "negated_reversed"]
    boot = (
        f"participant-clustered percentile bootstrap ({cfg.bootstrap_replicates} replicates, "
        f"seed {cfg.bootstrap_seed})"
    )
    for metric in (*CORE_METRICS, *FILTER_METRICS):
        sub = items[items["metric"] == metric].dropna(subset=cols)
        sessions = sorted(int(x) for x in sub["session"].unique())
        for session in sessions:
            rows = sub[sub["session"] == session]
            if len(rows) < 3:
                continue
            alpha, ci = cronbach_alpha(rows[cols])
            recs.append(_alpha_record(metric, alpha, ci, len(rows), session, "Feldt"))
        if len(sessions) > 1 and len(sub) >= 3:
            alpha, ci = cronbach_alpha_clustered(
                sub[cols], sub["participant"], cfg.bootstrap_replicates, cfg.bootstrap_seed
            )
            rec = _alpha_record(metric, alpha, ci, len(sub), None, boot)
            rec["sessions"] = sessions
            rec["participants"] = int(sub["participant"].nunique())
            recs.append(rec)
    return recs


def _alpha_record(
    metric: str, alpha: float, ci: Any, n: int, session: int | None, method: str
) -> dict[str, Any]:
    rec = _record(
        metric=metric,
        measure="likert",
        test="cronbach_alpha",
        session=session,
        alpha=alpha,
        ci=[float(ci[0]), float(ci[1])],
        n=n,
    )
    rec["ci_method"] = method
    return rec


def _long(frame: pd.DataFrame, column: str) -> pd.DataFrame:
    return frame[["participant", "group", "session", column]].rename(columns={column: "value"})


_NO_VALUE = {"final_lap_time": "no completed lap"}
"""How a missing value of a measure reads in a note (else "no values")."""


def _scoped(
    long: pd.DataFrame, key: str, scope: Mapping[str, Sequence[str]] | None
) -> tuple[pd.DataFrame, list[str] | None]:
    """``long`` restricted to the conditions the metric table lets ``key`` compare."""
    if not scope or key not in scope:
        return long, None
    codes = list(scope[key])
    return long[long["group"].isin(codes)], codes


def _with_groups(recs: list[dict[str, Any]], codes: list[str] | None) -> list[dict[str, Any]]:
    if codes is not None:
        for r in recs:
            r["groups"] = codes
    return recs


def _why_untested(long: pd.DataFrame, sessions: Sequence[int], key: str) -> str:
    """Why a measure gave no test, in words without a comma or a colon (`notes.tidy`)."""
    data = long.dropna(subset=["value", "group"])
    data = data[data["session"].isin(sessions)]
    missing = [s for s in sessions if not (data["session"] == s).any()]
    nothing = _NO_VALUE.get(key, "no values")
    both = " and ".join(str(s) for s in sessions)
    if missing:
        where = " or ".join(str(s) for s in missing)
        need = f" (the test needs sessions {both})" if len(sessions) > 1 else ""
        return f"{nothing} in session {where}{need}"
    per = data.groupby("participant")["session"].nunique()
    complete = data[data["participant"].isin(per[per == len(sessions)].index)]
    groups = complete["group"].nunique()
    if groups < 2:
        what = f"values in both sessions {both}" if len(sessions) > 1 else "values"
        return f"{'no group' if groups == 0 else 'only one group'} has participants with {what}"
    return "too few participants for a residual degree of freedom"


def _note_untested(
    recs: list[dict[str, Any]], label: str, why: str, notes: list[str]
) -> list[dict[str, Any]]:
    if not recs:
        notes.append(f"{label}: {why}, not tested.")
    return recs


def run_procedure(
    metrics: pd.DataFrame,
    likert: pd.DataFrame,
    cfg: ProcedureConfig | None = None,
    notes: list[str] | None = None,
    order: Sequence[str] | None = None,
    names: MetricLabels | None = None,
    scope: Mapping[str, Sequence[str]] | None = None,
) -> list[dict[str, Any]]:
    """Every test of the paper on the session metrics and Likert scores.

    Parameters
    ----------
    metrics : DataFrame
        `hcsf_analysis.metrics.session_metrics` output (may be empty).
    likert : DataFrame
        `hcsf_analysis.metrics.likert_scores` output (may be empty).
    cfg : ProcedureConfig, optional
    notes : list of str, optional
        Receives a line for each measure that could not be tested, with the cause.
    order : sequence of str, optional
        Condition codes in protocol order (the order of Tukey pairs).
    names : MetricLabels, optional
        The questionnaire metrics' labels, for the notes.
    scope : mapping, optional
        Metric-table row → the condition codes it compares (`MetricTable.scope`); rows
        not listed compare every group.
    """
    cfg = cfg or ProcedureConfig()
    notes = notes if notes is not None else []
    names = names or MetricLabels()
    recs: list[dict[str, Any]] = []
    for m in TRAJECTORY_REPEATED:
        if metrics.empty or m.measure not in metrics or metrics[m.measure].notna().sum() == 0:
            notes.append(f"{m.label}: no data, not tested.")
            continue
        long, codes = _scoped(_long(metrics, m.measure), m.measure, scope)
        found = repeated_tests(long, m.metric, m.measure, cfg, order)
        if not found:
            found = _assisted_only(long, m, cfg, order, notes)
        recs += _with_groups(found, codes)
    recs += reliance_tests(metrics, cfg, notes, order, scope)
    for m in TRAJECTORY_SINGLE:
        if metrics.empty or m.measure not in metrics or metrics[m.measure].notna().sum() == 0:
            notes.append(f"{m.label}: no data, not tested.")
            continue
        long, codes = _scoped(_long(metrics, m.measure), m.measure, scope)
        found = single_session_tests(long, m.metric, m.measure, cfg.assisted_session, cfg, order)
        why = _why_untested(long, [cfg.assisted_session], m.measure)
        recs += _with_groups(_note_untested(found, m.label, why, notes), codes)
    for metric in (*CORE_METRICS, *FILTER_METRICS):
        sub = likert[likert["metric"] == metric] if not likert.empty else likert
        label = f"{names.label(metric)} score"
        if sub.empty:
            notes.append(f"{label}: no responses, not tested.")
            continue
        long, codes = _scoped(sub.rename(columns={"score": "value"}), metric, scope)
        if metric in CORE_METRICS:
            found = repeated_tests(long, metric, "likert", cfg, order)
            why = _why_untested(long, cfg.sessions, metric)
        else:
            found = single_session_tests(long, metric, "likert", cfg.assisted_session, cfg, order)
            why = _why_untested(long, [cfg.assisted_session], metric)
        recs += _with_groups(_note_untested(found, label, why, notes), codes)
    return recs


def _assisted_only(
    long: pd.DataFrame,
    m: Measure,
    cfg: ProcedureConfig,
    order: Sequence[str] | None,
    notes: list[str],
) -> list[dict[str, Any]]:
    """A repeated measure that cannot be compared across sessions (say, no completed lap
    in session 1) is still tested in the assisted session alone, with a note saying why."""
    why = _why_untested(long, cfg.sessions, m.measure)
    found = single_session_tests(long, m.metric, m.measure, cfg.assisted_session, cfg, order)
    if found:
        notes.append(
            f"{m.label}: {why}; session {cfg.assisted_session} alone was tested "
            "(one-way ANOVA, then Tukey HSD)."
        )
        return found
    single = _why_untested(long, [cfg.assisted_session], m.measure)
    notes.append(f"{m.label}: {why} and {single}, not tested.")
    return []


def reliance_tests(
    metrics: pd.DataFrame,
    cfg: ProcedureConfig | None = None,
    notes: list[str] | None = None,
    order: Sequence[str] | None = None,
    scope: Mapping[str, Sequence[str]] | None = None,
) -> list[dict[str, Any]]:
    """The over-reliance check: each trajectory measure, session 1 against session 3 by
    group (mixed ANOVA → simple main effects → Tukey; change 3 − 1 → ANOVA → Tukey).

    Records have metric `RELIANCE_METRIC`, the trajectory measure's name and ``sessions``.
    """
    cfg = cfg or ProcedureConfig()
    notes = notes if notes is not None else []
    if cfg.reliance_sessions is None:
        return []
    first, last = cfg.reliance_sessions
    label = f"Over-reliance (session {first} vs {last})"
    if metrics.empty or not {first, last} <= set(metrics["session"]):
        notes.append(f"{label}: no session-{first} and session-{last} data to compare, not tested.")
        return []
    reliance = replace(cfg, sessions=(first, last))
    recs: list[dict[str, Any]] = []
    for m in TRAJECTORY_REPEATED:
        if m.measure not in metrics or metrics[m.measure].notna().sum() == 0:
            continue
        long, codes = _scoped(_long(metrics, m.measure), m.measure, scope)
        found = repeated_tests(long, RELIANCE_METRIC, m.measure, reliance, order)
        why = _why_untested(long, (first, last), m.measure)
        recs += _with_groups(_note_untested(found, f"{label}: {m.label}", why, notes), codes)
    for r in recs:
        r["sessions"] = [first, last]
    return recs

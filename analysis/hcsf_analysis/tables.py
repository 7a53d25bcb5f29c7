"""The paper's tables as frames, written as CSV and as LaTeX tabulars.

Groups appear in the study's protocol order under their display labels (``conditions``,
`hcsf_analysis.conditions`, read from the export), and metrics under the questionnaire's
labels (``names``, `hcsf_analysis.labels.MetricLabels`; by default a readable form of the id).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from hcsf_analysis.conditions import Conditions
from hcsf_analysis.labels import (
    MetricLabels,
    format_df,
    format_p,
    measure_label,
    upper_first,
    whole_df,
)

__all__ = [
    "CRONBACH_CAPTION",
    "RESULT_COLUMNS",
    "cronbach_table",
    "group_table",
    "results_caption",
    "results_table",
    "skill_caption",
    "to_latex",
    "write_table",
]

_LATEX_ESCAPES = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "<": r"$<$",
    ">": r"$>$",
    "±": r"$\pm$",
    "−": "--",
    "→": r"$\to$",
}


_LATEX_WORDS = {
    "η²p": r"$\eta^2_p$",
    "χ²": r"$\chi^2$",
    "Δ": r"$\Delta$",
    "η": r"$\eta$",
    "γ": r"$\gamma$",
}


def _escape(text: Any) -> str:
    out = str(text)
    marks = {}
    for i, (word, latex) in enumerate(_LATEX_WORDS.items()):
        if word in out:
            marks[f"\0{i}\0"] = latex
            out = out.replace(word, f"\0{i}\0")
    out = "".join(_LATEX_ESCAPES.get(ch, ch) for ch in out)
    for mark, latex in marks.items():
        out = out.replace(mark, latex)
    return out


def to_latex(frame: pd.DataFrame, caption: str, label: str) -> str:
    """A booktabs ``table``/``tabular`` for ``frame`` (needs ``\\usepackage{booktabs}``)."""
    cols = "l" + "c" * (len(frame.columns) - 1)
    lines = [
        r"\begin{table}[h!]",
        r"\centering",
        rf"\caption{{{_escape(caption)}}}",
        rf"\label{{{label}}}",
        rf"\begin{{tabular}}{{{cols}}}",
        r"\toprule",
        " & ".join(rf"\textbf{{{_escape(c)}}}" for c in frame.columns) + r" \\",
        r"\midrule",
    ]
    for row in frame.itertuples(index=False):
        lines.append(" & ".join(_escape("" if _missing(v) else v) for v in row) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}", ""]
    return "\n".join(lines)


def _missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and np.isnan(value))


def write_table(frame: pd.DataFrame, folder: Path, name: str, caption: str) -> list[Path]:
    """Write ``name.csv`` (full precision) and ``name.tex`` (as given) into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    csv, tex = folder / f"{name}.csv", folder / f"{name}.tex"
    frame.to_csv(csv, index=False)
    tex.write_text(to_latex(frame, caption, f"tab:{name}"), encoding="utf-8")
    return [csv, tex]


def group_table(
    participants: pd.DataFrame, *, conditions: Conditions
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The paper's group table: participants and skill (mean ± SD) per group.

    Returns the numeric table (CSV) and the display table (LaTeX, groups as columns).
    """
    present = conditions.order(participants["group"])
    stats = participants.groupby("group")["skill"].agg(["size", "mean", "std"]).reindex(present)
    numeric = pd.DataFrame(
        {
            "group": present,
            "label": [conditions.label(g) for g in present],
            "n": stats["size"].astype(int).to_numpy(),
            "skill_mean": stats["mean"].to_numpy(),
            "skill_sd": stats["std"].to_numpy(),
        }
    )

    def skill(g: str) -> str:
        mean, sd = stats.at[g, "mean"], stats.at[g, "std"]
        return "" if np.isnan(mean) else f"{mean:.2f} ± {0.0 if np.isnan(sd) else sd:.2f}"

    display = pd.DataFrame(
        {
            "Group": ["Number of participants", "Average initial skill level"],
            **{conditions.label(g): [str(int(stats.at[g, "size"])), skill(g)] for g in present},
        }
    )
    return numeric, display


def skill_caption(records: list[dict[str, Any]]) -> str:
    """The group table's caption with the skill ANOVA (the paper's Table I)."""
    base = "Participants and average initial skill level (mean ± SD) per group"
    anova = next((r for r in records if r["metric"] == "skill" and r["test"] == "anova"), None)
    if anova is None:
        return base + "."
    return (
        f"{base}. One-way ANOVA of skill across groups: F({_dfs(anova)}) = "
        f"{anova['F']:.2f}, {format_p(anova['p'])}, η²p = {anova['np2']:.3f}."
    )


def _alpha_where(r: dict[str, Any]) -> str:
    if r["session"] is not None:
        return f"session {r['session']}"
    sessions = r.get("sessions") or []
    return "pooled" + (f" (sessions {', '.join(map(str, sessions))})" if sessions else "")


def cronbach_table(
    records: list[dict[str, Any]], names: MetricLabels | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Cronbach's alpha per metric, per session and pooled, with its 95% CI and how the
    interval was made (Feldt per session; a participant-clustered bootstrap pooled, since
    the pooled rows repeat the same people). Numeric: ids; display: labels."""
    names = names or MetricLabels()
    rows = [r for r in records if r["test"] == "cronbach_alpha"]
    numeric = pd.DataFrame(
        {
            "metric": [r["metric"] for r in rows],
            "label": [names.label(r["metric"]) for r in rows],
            "session": [r["session"] if r["session"] is not None else "pooled" for r in rows],
            "alpha": [r["alpha"] for r in rows],
            "ci_low": [r["ci"][0] for r in rows],
            "ci_high": [r["ci"][1] for r in rows],
            "ci_method": [r.get("ci_method", "Feldt") for r in rows],
            "n": [r["n"] for r in rows],
            "participants": [r.get("participants", r["n"]) for r in rows],
        }
    )
    display = pd.DataFrame(
        {
            "Metric": [names.label(r["metric"]) for r in rows],
            "Sessions": [_alpha_where(r) for r in rows],
            "Cronbach's alpha": [f"{r['alpha']:.3f}" for r in rows],
            "95% CI": [f"[{r['ci'][0]:.3f}, {r['ci'][1]:.3f}]" for r in rows],
            "CI method": [r.get("ci_method", "Feldt") for r in rows],
            "n (rows / participants)": [
                f"{r['n']} / {r.get('participants', r['n'])}" for r in rows
            ],
        }
    )
    return numeric, display


CRONBACH_CAPTION = (
    "Cronbach's alpha of each metric's two statements, per session (one row per participant, "
    "Feldt's 95% CI) and pooled over the sessions (the same participants answer in each, so "
    "the rows are not independent: 95% CI by a participant-clustered percentile bootstrap, "
    "seeded as stated)."
)


def _fmt_p(p: Any) -> str:
    if _missing(p):
        return ""
    return "< .001" if p < 0.001 else f"{p:.3f}".removeprefix("0")


_TESTS = {
    "mixed_anova": "Mixed ANOVA",
    "sme": "Simple main effect",
    "anova": "One-way ANOVA",
    "tukey": "Tukey HSD",
    "difference": "Difference (the procedure's chain)",
    "tost": "Equivalence (TOST)",
    "gee_poisson": "Counts: Poisson GEE",
    "gee_negbin": "Counts: negative-binomial GEE",
}
_EFFECTS = {"group": "Group", "session": "Session", "interaction": "Group × session"}


def results_caption(metric: str, ss_type: int, names: MetricLabels | None = None) -> str:
    """What a results table holds: the metric's label, the tests, the sums of squares and the
    stars."""
    what = (names or MetricLabels()).label(metric)
    if metric == "over_reliance":
        what += " (sessions 1 and 3)"
    return (
        f"{what}: mixed ANOVA (Type {'III' if ss_type == 3 else 'II'} sums of squares; "
        "within: session, between: group), simple main effects (one-way ANOVA per session), "
        "one-way ANOVA of change scores and single-session measures, Tukey HSD "
        "(Tukey–Kramer) with the mean difference and its simultaneous 95% CI; the verdicts' "
        "difference and equivalence (TOST, 90% CI, margin of the protocol's metric table) "
        "tests with Holm-adjusted p within their hypothesis' family. Measures that exist "
        "only under a filter compare the filter conditions only. "
        "* p < .05, ** p < .01, *** p < .001 (the adjusted p where there is one)."
    )


def _where(r: dict[str, Any]) -> str:
    sessions = r.get("sessions") or [1, 2]
    if r["measure"].endswith(("_change", "_count")):  # a count piece: the rate ratio 2 / 1
        return f"change {sessions[0]}→{sessions[1]}"
    if r["test"] in ("mixed_anova", "gee_poisson", "gee_negbin"):
        return f"{sessions[0]} and {sessions[1]}"
    return "" if r["session"] is None else str(r["session"])


def _fmt_d(r: dict[str, Any]) -> str:
    d = r.get("d")
    if _missing(d):
        return ""
    ci = r.get("d_ci")
    inside = "" if not ci or _missing(ci[0]) else f" [{ci[0]:.2f}, {ci[1]:.2f}]"
    return f"d = {d:.2f}{inside}"


def _display_row(r: dict[str, Any], conditions: Conditions, names: MetricLabels) -> dict[str, str]:
    holm = ""
    if r["test"] in ("tukey", "difference", "tost"):
        what = f"{conditions.label(r['a'])} − {conditions.label(r['b'])}"
        ci = r.get("ci")
        diff = "" if _missing(r.get("diff")) else f"{r['diff']:.3g}"
        if diff and ci and not _missing(ci[0]):
            diff += f" [{ci[0]:.3g}, {ci[1]:.3g}]"
        if r["test"] == "tukey":
            q = r.get("q")
            stat = "" if q is None else f"q({r.get('k')}, {format_df(r['df2'])}) = {q:.2f}"
        elif r["test"] == "tost":
            stat = f"margin ±{r['margin']:g} {r['unit']} (90% CI)"
        else:
            stat = " → ".join(step["test"] for step in r.get("chain", []))
        size = _fmt_d(r)
        if r.get("family"):
            holm = f"{_fmt_p(r.get('p_holm'))} ({r['family']}, {r.get('family_size')} tests)"
            if r.get("family_size") == 1:
                holm = f"{_fmt_p(r['p'])} (single test in {r['family']}: not adjusted)"
    elif r["test"] in ("gee_poisson", "gee_negbin"):
        what = _EFFECTS["interaction"]
        diff = ""
        stat = "" if _missing(r["chi2"]) else f"Wald χ²({format_df(r['df1'])}) = {r['chi2']:.2f}"
        size = "" if _missing(r["dispersion"]) else f"dispersion = {r['dispersion']:.2f}"
    else:
        what = _EFFECTS.get(r.get("effect") or "", "Group")
        diff = ""
        stat = "" if _missing(r["F"]) else f"F({_dfs(r)}) = {r['F']:.2f}"
        size = "" if _missing(r["np2"]) else f"η²p = {r['np2']:.3f}"
    if r.get("groups"):
        what += " (" + ", ".join(conditions.label(g) for g in r["groups"]) + ")"
    return {
        "Measure": upper_first(measure_label(r["metric"], r["measure"], names)),
        "Test": _TESTS.get(r["test"], r["test"]),
        "Session": _where(r),
        "Effect / pair": what,
        "Difference [CI]": diff,
        "Statistic": stat,
        "p": _fmt_p(r["p"]),
        "p (Holm, family)": holm,
        "Effect size": size,
        "Sig.": r["stars"],
    }


RESULT_COLUMNS: tuple[str, ...] = (
    "metric",
    "measure",
    "test",
    "effect",
    "session",
    "a",
    "b",
    "groups",
    "df1",
    "df2",
    "F",
    "chi2",
    "p",
    "family",
    "family_size",
    "p_holm",
    "np2",
    "diff",
    "ci_low",
    "ci_high",
    "margin",
    "d",
    "d_ci_low",
    "d_ci_high",
    "normality_p",
    "variance_p",
    "dispersion",
    "ss_type",
    "n",
    "stars",
)
"""results.csv's columns: every test's statistic, its Holm-adjusted p and family where it
is a verdict's test, its effect size (η²p of an ANOVA effect; Cohen's d with its 95% CI
for a pair), and for an ANOVA its assumption checks (Shapiro–Wilk p of the residuals,
Brown–Forsythe p of equal variances; a note, not a gate); for a count model
(``gee_poisson``, ``gee_negbin``) the Wald χ² of group × session with df1 and the Pearson
dispersion of the Poisson fit."""


def _dfs(r: dict[str, Any]) -> str:
    """An F test's degrees of freedom as printed: "2, 80"."""
    return f"{format_df(r['df1'])}, {format_df(r['df2'])}"


def _numeric_row(r: dict[str, Any]) -> dict[str, Any]:
    row = {k: r.get(k) for k in RESULT_COLUMNS}
    row.update({"df1": whole_df(r.get("df1")), "df2": whole_df(r.get("df2"))})
    ci, d_ci = r.get("ci") or [None, None], r.get("d_ci") or [None, None]
    row.update({"ci_low": ci[0], "ci_high": ci[1], "d_ci_low": d_ci[0], "d_ci_high": d_ci[1]})
    row["groups"] = " ".join(r["groups"]) if r.get("groups") else None
    return row


def results_table(
    records: list[dict[str, Any]], *, conditions: Conditions, names: MetricLabels | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every test (except Cronbach) with its statistic: numeric and display versions.

    The display table has a ``Metric`` column (to split it per metric) and, per row, the
    measure and test in words, F(df1, df2) with η²p, or for a Tukey pair the difference
    with its 95% CI, q(k, df) and Cohen's d; p to three decimals ("< .001"). Metrics are
    named by ``names`` (the questionnaire's labels).
    """
    names = names or MetricLabels()
    rows = [r for r in records if r["test"] != "cronbach_alpha"]
    numeric_rows = [_numeric_row(r) for r in rows]
    numeric = pd.DataFrame(numeric_rows, columns=list(RESULT_COLUMNS))
    for column in ("df1", "df2"):  # whole numbers stay ints ("80", not "80.0"); Welch's df not
        numeric[column] = pd.Series([row[column] for row in numeric_rows], dtype=object)
    display = [{"Metric": r["metric"], **_display_row(r, conditions, names)} for r in rows]
    return numeric, pd.DataFrame(display)

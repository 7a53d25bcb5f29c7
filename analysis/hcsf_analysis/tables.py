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
from hcsf_analysis.labels import MetricLabels, format_p, measure_label, upper_first

__all__ = [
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


_LATEX_WORDS = {"η²p": r"$\eta^2_p$", "Δ": r"$\Delta$", "η": r"$\eta$", "γ": r"$\gamma$"}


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
        f"{base}. One-way ANOVA of skill across groups: F({anova['df1']}, {anova['df2']}) = "
        f"{anova['F']:.2f}, {format_p(anova['p'])}, η²p = {anova['np2']:.3f}."
    )


def cronbach_table(
    records: list[dict[str, Any]], names: MetricLabels | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Cronbach's alpha per metric with its 95% CI (numeric: ids; display: labels)."""
    names = names or MetricLabels()
    rows = [r for r in records if r["test"] == "cronbach_alpha"]
    numeric = pd.DataFrame(
        {
            "metric": [r["metric"] for r in rows],
            "label": [names.label(r["metric"]) for r in rows],
            "alpha": [r["alpha"] for r in rows],
            "ci_low": [r["ci"][0] for r in rows],
            "ci_high": [r["ci"][1] for r in rows],
            "n": [r["n"] for r in rows],
        }
    )
    display = pd.DataFrame(
        {
            "Metric": [names.label(r["metric"]) for r in rows],
            "Cronbach's alpha": [f"{r['alpha']:.3f}" for r in rows],
            "95% CI": [f"[{r['ci'][0]:.3f}, {r['ci'][1]:.3f}]" for r in rows],
            "n": [str(r["n"]) for r in rows],
        }
    )
    return numeric, display


def _fmt_p(p: Any) -> str:
    if _missing(p):
        return ""
    return "< .001" if p < 0.001 else f"{p:.3f}".removeprefix("0")


_TESTS = {
    "mixed_anova": "Mixed ANOVA",
    "sme": "Simple main effect",
    "anova": "One-way ANOVA",
    "tukey": "Tukey HSD",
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
        "(Tukey–Kramer) with the mean difference and its simultaneous 95% CI. "
        "* p < .05, ** p < .01, *** p < .001."
    )


def _where(r: dict[str, Any]) -> str:
    sessions = r.get("sessions") or [1, 2]
    if r["measure"].endswith("_change"):
        return f"change {sessions[0]}→{sessions[1]}"
    if r["test"] == "mixed_anova":
        return f"{sessions[0]} and {sessions[1]}"
    return "" if r["session"] is None else str(r["session"])


def _display_row(r: dict[str, Any], conditions: Conditions, names: MetricLabels) -> dict[str, str]:
    if r["test"] == "tukey":
        what = f"{conditions.label(r['a'])} − {conditions.label(r['b'])}"
        ci = r.get("ci")
        diff = f"{r['diff']:.3g}" + (f" [{ci[0]:.3g}, {ci[1]:.3g}]" if ci else "")
        q = r.get("q")
        stat = "" if q is None else f"q({r.get('k')}, {r['df2']}) = {q:.2f}"
        size = "" if _missing(r.get("d")) else f"d = {r['d']:.2f}"
    else:
        what = _EFFECTS.get(r["effect"] or "", "Group")
        diff = ""
        stat = "" if _missing(r["F"]) else f"F({r['df1']}, {r['df2']}) = {r['F']:.2f}"
        size = "" if _missing(r["np2"]) else f"η²p = {r['np2']:.3f}"
    return {
        "Measure": upper_first(measure_label(r["metric"], r["measure"], names)),
        "Test": _TESTS.get(r["test"], r["test"]),
        "Session": _where(r),
        "Effect / pair": what,
        "Difference [95% CI]": diff,
        "Statistic": stat,
        "p": _fmt_p(r["p"]),
        "Effect size": size,
        "Sig.": r["stars"],
    }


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
    keys = [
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
        "ss_type",
        "n",
        "stars",
    ]
    numeric = pd.DataFrame([{k: r.get(k) for k in keys} for r in rows], columns=keys)
    display = [{"Metric": r["metric"], **_display_row(r, conditions, names)} for r in rows]
    return numeric, pd.DataFrame(display)

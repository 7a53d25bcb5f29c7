"""The paper's tables as frames, written as CSV and as LaTeX tabulars.

Groups appear in the study's protocol order under their display labels (``conditions``,
`hcsf_analysis.conditions`, read from the export).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from hcsf_analysis.conditions import Conditions

__all__ = [
    "cronbach_table",
    "group_table",
    "results_table",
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


def _escape(text: Any) -> str:
    return "".join(_LATEX_ESCAPES.get(ch, ch) for ch in str(text))


def to_latex(frame: pd.DataFrame, caption: str, label: str) -> str:
    """A plain ``table``/``tabular`` (booktabs-free, compiles anywhere) for ``frame``."""
    cols = "l" + "c" * (len(frame.columns) - 1)
    lines = [
        r"\begin{table}[h!]",
        r"\centering",
        rf"\caption{{{_escape(caption)}}}",
        rf"\label{{{label}}}",
        rf"\begin{{tabular}}{{{cols}}}",
        r"\hline",
        " & ".join(rf"\textbf{{{_escape(c)}}}" for c in frame.columns) + r" \\ \hline",
    ]
    for row in frame.itertuples(index=False):
        lines.append(" & ".join(_escape("" if _missing(v) else v) for v in row) + r" \\")
    lines += [r"\hline", r"\end{tabular}", r"\end{table}", ""]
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
            "": ["Number of participants", "Average initial skill level"],
            **{conditions.label(g): [str(int(stats.at[g, "size"])), skill(g)] for g in present},
        }
    )
    return numeric, display


def cronbach_table(records: list[dict[str, Any]]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Cronbach's alpha per metric with its 95% CI (numeric and display)."""
    rows = [r for r in records if r["test"] == "cronbach_alpha"]
    numeric = pd.DataFrame(
        {
            "metric": [r["metric"] for r in rows],
            "alpha": [r["alpha"] for r in rows],
            "ci_low": [r["ci"][0] for r in rows],
            "ci_high": [r["ci"][1] for r in rows],
            "n": [r["n"] for r in rows],
        }
    )
    display = pd.DataFrame(
        {
            "Metric": [r["metric"].capitalize() for r in rows],
            "Cronbach's alpha": [f"{r['alpha']:.3f}" for r in rows],
            "95% CI": [f"[{r['ci'][0]:.3f}, {r['ci'][1]:.3f}]" for r in rows],
            "n": [str(r["n"]) for r in rows],
        }
    )
    return numeric, display


def _fmt_p(p: Any) -> str:
    if _missing(p):
        return ""
    return "< .001" if p < 0.001 else f"{p:.3f}"


def results_table(
    records: list[dict[str, Any]], *, conditions: Conditions
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every test (except Cronbach) with its statistic: numeric and display versions."""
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
    display_rows = []
    for r in rows:
        if r["test"] == "tukey":
            what = f"{conditions.label(r['a'])} − {conditions.label(r['b'])}"
            stat = f"diff = {r['diff']:.3g}"
        else:
            what = r["effect"] or ""
            stat = "" if _missing(r["F"]) else f"F({r['df1']}, {r['df2']}) = {r['F']:.2f}"
        where = (
            "change"
            if r["measure"].endswith("_change")
            else ("" if r["session"] is None else f"S{r['session']}")
        )
        display_rows.append(
            {
                "Metric": r["metric"],
                "Measure": r["measure"],
                "Test": r["test"],
                "Where": where,
                "Effect / pair": what,
                "Statistic": stat,
                "p": _fmt_p(r["p"]),
                "np2": "" if _missing(r["np2"]) else f"{r['np2']:.3f}",
                "": r["stars"],
            }
        )
    return numeric, pd.DataFrame(display_rows)

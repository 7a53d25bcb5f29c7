"""The studies' verdicts as power: per claim, size and verdict a probability with its
Monte-Carlo (Wilson) interval; and the files of `hcsf power` (docs/power.md)."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import plotly.graph_objects as go
from scipy.stats import norm

from hcsf_analysis.hypotheses import VERDICTS
from hcsf_analysis.power.simulate import StudyOutcome
from hcsf_analysis.report import write_static

__all__ = [
    "CSV_COLUMNS",
    "MC_CONFIDENCE",
    "TARGET",
    "needed_sizes",
    "power_figure",
    "power_table",
    "preregistration",
    "significance_rates",
    "wilson",
    "write_outputs",
]

CSV_COLUMNS = ("claim", "participants", "verdict", "probability", "ci_low", "ci_high")
MC_CONFIDENCE = 0.95
"""The confidence of the Monte-Carlo intervals."""
TARGET = 0.8
"""The power the preregistration paragraph looks for."""


def wilson(hits: int, trials: int, confidence: float = MC_CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a proportion ``hits / trials``.

    Examples
    --------
    >>> [round(x, 4) for x in wilson(8, 10)]
    [0.4902, 0.9433]
    """
    if trials <= 0:
        return (math.nan, math.nan)
    z = float(norm.ppf(0.5 + confidence / 2))
    p = hits / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = (
        z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    )
    return (max(0.0, centre - half), min(1.0, centre + half))


def power_table(outcomes: Sequence[StudyOutcome], sizes: Sequence[int]) -> pd.DataFrame:
    """One row per claim, size and verdict (every verdict of the report, 0 included)."""
    claims = list(dict.fromkeys(c for o in outcomes for c in o.verdicts))
    rows = []
    for claim in claims:
        for n in sizes:
            got = [o.verdicts.get(claim) for o in outcomes if o.participants == n]
            for verdict in VERDICTS:
                hits = sum(v == verdict for v in got)
                low, high = wilson(hits, len(got))
                rows.append((claim, n, verdict, hits / len(got), low, high))
    return pd.DataFrame(rows, columns=list(CSV_COLUMNS))


def significance_rates(
    outcomes: Sequence[StudyOutcome], sizes: Sequence[int]
) -> list[dict[str, Any]]:
    """Per omnibus test and size: how often p < level, with its Wilson interval."""
    tests = list(dict.fromkeys(t for o in outcomes for t in o.significant))
    out = []
    for test in tests:
        for n in sizes:
            got = [
                o.significant[test]
                for o in outcomes
                if o.participants == n and test in o.significant
            ]
            if not got:
                continue
            low, high = wilson(sum(got), len(got))
            out.append({"test": test, "participants": n, "studies": len(got),
                        "rate": sum(got) / len(got), "ci_low": low, "ci_high": high})  # fmt: skip
    return out


def power_figure(table: pd.DataFrame) -> go.Figure:
    """P(supported) against N, one line per claim, with the Monte-Carlo intervals."""
    fig = go.Figure()
    rows = table[table["verdict"] == "supported"]
    for claim, sub in rows.groupby("claim", sort=False):
        fig.add_trace(
            go.Scatter(
                x=sub["participants"],
                y=sub["probability"],
                mode="lines+markers",
                name=str(claim),
                error_y={
                    "type": "data",
                    "symmetric": False,
                    "array": sub["ci_high"] - sub["probability"],
                    "arrayminus": sub["probability"] - sub["ci_low"],
                },
            )
        )
    fig.add_hline(y=TARGET, line_dash="dot", annotation_text=f"{TARGET:.0%}")
    fig.update_layout(
        title="Power: probability that each claim is supported",
        xaxis_title="participants (N)",
        yaxis={"title": "P(verdict = supported)", "range": [0, 1.02]},
        template="simple_white",
        legend={"orientation": "h", "y": -0.25},
        height=620,
    )
    return fig


def _needed(table: pd.DataFrame, claim: str) -> int | None:
    rows = table[(table["claim"] == claim) & (table["verdict"] == "supported")]
    enough = rows[rows["probability"] >= TARGET]
    return int(enough["participants"].min()) if not enough.empty else None


def needed_sizes(table: pd.DataFrame) -> dict[str, int | None]:
    """Per claim the smallest simulated N whose P(supported) ≥ `TARGET` (None: none)."""
    return {c: _needed(table, c) for c in dict.fromkeys(table["claim"])}


def preregistration(table: pd.DataFrame, inputs: Mapping[str, Any]) -> str:
    """A paragraph for a preregistration: how the sample size was chosen and what it buys."""
    sizes = sorted(int(n) for n in table["participants"].unique())
    claims = list(dict.fromkeys(table["claim"]))
    need = {c: _needed(table, c) for c in claims}
    reached = [n for n in need.values() if n is not None]
    largest = max(sizes)
    parts = []
    for claim in claims:
        p = table[(table["claim"] == claim) & (table["verdict"] == "supported")
                  & (table["participants"] == largest)].iloc[0]  # fmt: skip
        where = f"N = {need[claim]}" if need[claim] else f"not reached by N = {largest}"
        parts.append(f"{claim} ({where}; at N = {largest}: {p.probability:.2f}, "
                     f"95% MC interval {p.ci_low:.2f}–{p.ci_high:.2f})")  # fmt: skip
    effects = inputs.get("effects") or {}
    assumed = (
        "with the assumed effects "
        + ", ".join(f"{k} = {v:g}" for k, v in effects.items())
        + " (HCSF minus the compared condition, in the metric's unit) and the pilot's "
        "differences elsewhere"
        if effects
        else "with the pilot's group × session means as the effects"
    )
    choice = (
        f"All claims reach {TARGET:.0%} by N = {max(reached)}."
        if len(reached) == len(claims)
        else f"Not every claim reaches {TARGET:.0%} within the sizes simulated (up to N = {largest})."
    )
    return (
        f"Sample size was chosen by simulation (hcsf power, {inputs['studies']} simulated "
        f"studies per size, seed {inputs['seed']}). Per metric, the variance components "
        f"(participant, residual) and group × session means were fitted to a pilot of "
        f"{inputs['pilot_participants']} participants by a linear mixed model, {assumed}. Each "
        f"simulated study of N ∈ {{{', '.join(map(str, sizes))}}} participants (groups as "
        "balanced assignment leaves them) was analysed with the preregistered procedure "
        "itself: mixed ANOVA → simple main effects → Tukey HSD (one-way ANOVA → Tukey for "
        "change scores and single-session measures), TOST against the protocol's "
        "equivalence margins, Holm within each hypothesis, and the verdict rules of the "
        "report. The smallest N at which each claim is supported with probability "
        f"≥ {TARGET:.0%}: " + "; ".join(parts) + f". {choice}\n"
    )


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path`` and rename it: never half a file."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_outputs(
    out: Path, table: pd.DataFrame, record: Mapping[str, Any], static: bool
) -> tuple[list[str], list[str]]:
    """power.csv, power.json, power.html (and .png/.svg when ``static``) and
    preregistration.md in ``out``; returns (files written, notes)."""
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "power.csv", table.to_csv(index=False, float_format="%.6g"))
    write_text_atomic(out / "power.json", json.dumps(record, indent=2, sort_keys=False) + "\n")
    fig = power_figure(table)
    fig.write_html(out / "power.html", include_plotlyjs=True, full_html=True)
    write_text_atomic(out / "preregistration.md", preregistration(table, record["inputs"]))
    written = ["power.csv", "power.json", "power.html", "preregistration.md"]
    notes: list[str] = []
    if static:
        written += write_static({"power": fig}, out, notes)
    return written, notes

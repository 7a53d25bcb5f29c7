"""The simulated filter study's tables read and reported: the paper check, text, CSV, pages.

``filters.csv`` (one row per condition × skill) and ``gamma_sweep.csv`` (one row per γ, the
export format's ``ablation.csv`` columns) come from ``hcsf evaluate-filters``, which drives
them on the platform (``hcsf.study.filter_eval``); everything here reads those tables only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from hcsf_analysis.figures import ablation_figures

#: What each filters.csv column is called on the page.
LABELS = {
    "failures_per_min": "failures / min",
    "out_of_track_per_min": "out-of-track / min",
    "collisions_per_min_near_opponent": "collisions / min within 3 m",
    "intervention_rate": "intervention rate",
    "im_mean": "mean I.M.",
    "id_mean": "mean I.D. (intervened steps)",
    "jerk_mean": "mean jerk (m/s³)",
}


def hcsf_against_paper(
    table: pd.DataFrame, kinds: Mapping[str, str]
) -> list[tuple[str, bool | None, str]]:
    """The paper's trajectory findings checked against ``filters.csv``: (claim, met, figures).

    ``kinds`` maps each condition code to its filter kind (``hcsf``, ``lrsf``, ``none``), as the
    protocol declares it: HCSF, LRSF and no filter are found by kind, never by code. With
    several conditions of a kind every HCSF condition is checked against every condition of
    the other kind, each claim prefixed with the pair's codes. ``met`` is None when the table
    lacks the conditions or skills a claim needs.
    """
    hcsf, lrsf, none = (
        [code for code, k in kinds.items() if k == kind] for kind in ("hcsf", "lrsf", "none")
    )
    against_none = [(h, u) for h in hcsf for u in none]
    against_lrsf = [(h, lr) for h in hcsf for lr in lrsf]
    checks: list[tuple[str, bool | None, str]] = []
    for h, u in against_none or [(None, None)]:
        prefix = f"[{h} vs {u}] " if len(against_none) > 1 else ""
        checks += [(prefix + c, met, f) for c, met, f in _against_none(table, h, u)]
    for h, lr in against_lrsf or [(None, None)]:
        prefix = f"[{h} vs {lr}] " if len(against_lrsf) > 1 else ""
        checks += [(prefix + c, met, f) for c, met, f in _against_lrsf(table, h, lr)]
    return checks


def _pooled(
    table: pd.DataFrame, code: str | None, col: str, skills: Sequence[int] | None = None
) -> float:
    """Mean of ``col`` over the rows of condition ``code`` (and ``skills``); NaN without rows
    (or without such a condition, ``code`` None)."""
    t = table.set_index(["condition", "skill"])
    if code is None or code not in t.index.get_level_values(0):
        return np.nan
    rows = t.loc[code]
    if skills is not None:
        rows = rows[rows.index.isin(skills)]
    return float(rows[col].mean()) if len(rows) else np.nan


def _against_none(
    table: pd.DataFrame, h: str | None, u: str | None
) -> list[tuple[str, bool | None, str]]:
    """HCSF condition ``h`` against no-filter condition ``u``: failures cut for skill <= 3."""
    low = [s for s in (1, 2, 3) if s in table["skill"].to_numpy()]
    hf, uf = _pooled(table, h, "failures_per_min", low), _pooled(table, u, "failures_per_min", low)
    cut = 1.0 - hf / uf if uf > 0 else np.nan
    return [
        (
            "HCSF cuts failures/min by >= 90% against unassisted (skill <= 3)",
            None if np.isnan(cut) else bool(cut >= 0.9),
            f"HCSF {hf:.3f}, unassisted {uf:.3f}, cut {cut:.1%}",
        )
    ]


def _against_lrsf(
    table: pd.DataFrame, h: str | None, lr: str | None
) -> list[tuple[str, bool | None, str]]:
    """HCSF condition ``h`` against LRSF condition ``lr``: the paper's comparisons."""
    pairs = [
        ("failures_per_min", "HCSF failures/min <= LRSF's", lambda a, b: a <= b),
        ("im_mean", "HCSF mean I.M. < LRSF's (paper 0.184 vs 0.305)", lambda a, b: a < b),
        (
            "intervention_rate",
            "HCSF intervenes more often than LRSF (paper 30.3% vs 19.7%)",
            lambda a, b: a > b,
        ),
        ("id_mean", "HCSF mean I.D. < LRSF's", lambda a, b: a < b),
        ("jerk_mean", "HCSF mean jerk < LRSF's", lambda a, b: a < b),
    ]
    checks: list[tuple[str, bool | None, str]] = []
    for col, claim, ok in pairs:
        a, b = _pooled(table, h, col), _pooled(table, lr, col)
        met = None if np.isnan(a) or np.isnan(b) else bool(ok(a, b))
        checks.append((claim, met, f"HCSF {a:.4g}, LRSF {b:.4g}"))
    return checks


def sweep_against_paper(sweep: pd.DataFrame) -> list[tuple[str, bool | None, str]]:
    """The paper's ablation trend: I.M. rises with γ, I.D. and jerk fall (Spearman's ρ sign)."""
    from scipy.stats import spearmanr

    out: list[tuple[str, bool | None, str]] = []
    for col, sign, claim in (
        ("im_mean", 1, "I.M. rises with γ"),
        ("id_mean", -1, "I.D. falls with γ"),
        ("jerk_mean", -1, "jerk falls with γ"),
    ):
        if len(sweep) < 3 or sweep[col].isna().any():
            out.append((claim, None, "too few γ values"))
            continue
        if sweep[col].nunique() < 2:
            out.append((claim, None, "the same value at every γ"))
            continue
        rho = float(spearmanr(sweep["gamma"], sweep[col]).statistic)
        out.append((claim, bool(np.sign(rho) == sign), f"Spearman ρ = {rho:+.2f}"))
    return out


def format_table(table: pd.DataFrame) -> str:
    """filters.csv as an aligned text table."""
    return table.to_string(index=False, float_format=lambda v: f"{v:.4g}", na_rep="-")


def format_warnings(warnings: pd.DataFrame) -> str:
    """warnings.csv as an aligned text table, shares (the ``share_*`` columns) as percentages."""
    if warnings.empty:
        return "(no unassisted condition with a monitor watching: no warning windows)"
    shown = warnings.drop(columns=["rule"]).copy()
    for col in [c for c in shown.columns if c.startswith("share_")]:
        shown[col] = shown[col].map(lambda v: "-" if pd.isna(v) else f"{v:.0%}")
    rules = "; ".join(
        f"{a}: {r}" for a, r in dict(zip(warnings["alarm"], warnings["rule"], strict=False)).items()
    )
    return (
        shown.to_string(index=False, float_format=lambda v: f"{v:.3g}", na_rep="-")
        + f"\nalarms: {rules}"
    )


def format_checks(checks: list[tuple[str, bool | None, str]]) -> str:
    """One line per claim: met / not met / n/a, the claim and its figures."""
    word = {True: "met", False: "NOT met", None: "n/a"}
    return "\n".join(f"[{word[met]:>7}] {claim}: {figures}" for claim, met, figures in checks)


def filters_figure(table: pd.DataFrame) -> go.Figure:
    """One bar panel per metric: skill on x, one bar per condition."""
    metrics = list(LABELS)
    fig = make_subplots(rows=len(metrics), cols=1, subplot_titles=[LABELS[m] for m in metrics])
    for code, rows in table.groupby("condition", sort=False):
        for r, metric in enumerate(metrics, start=1):
            fig.add_bar(
                x=rows["skill"].astype(str),
                y=rows[metric],
                name=str(code),
                legendgroup=str(code),
                showlegend=r == 1,
                row=r,
                col=1,
            )
    fig.update_layout(
        barmode="group", height=260 * len(metrics), title="Simulated session 2 by skill"
    )
    fig.update_xaxes(title_text="skill")
    return fig


def outputs(
    table: pd.DataFrame | None,
    sweep: pd.DataFrame | None,
    meta: dict[str, str],
    *,
    kinds: Mapping[str, str],
    warnings: pd.DataFrame | None = None,
) -> dict[str, str]:
    """filters.csv/.html, warnings.csv and gamma_sweep.csv/.txt with its two figures, as file
    name → text, in that order (the caller writes them: ``hcsf evaluate-filters --out``).
    ``meta`` heads filters.html and gamma_sweep.txt (track, minutes, seed, who drove).

    ``kinds`` (condition code → filter kind) tells the checks of filters.html which is which;
    ``warnings`` (evaluate-filters' warning windows) goes to warnings.csv and a table of
    filters.html.
    """
    files: dict[str, str] = {}
    header = "".join(f"<li>{k}: {v}</li>" for k, v in meta.items())
    if table is not None:
        files["filters.csv"] = table.to_csv(index=False)
        checks = format_checks(hcsf_against_paper(table, kinds)).replace("\n", "<br>")
        page = filters_figure(table).to_html(include_plotlyjs=True, full_html=False)
        warned = ""
        if warnings is not None:
            files["warnings.csv"] = warnings.to_csv(index=False)
            warned = (
                "<h2>Warning windows (the monitor watching the unassisted drives)</h2>"
                + warnings.to_html(index=False, float_format=lambda v: f"{v:.3g}", na_rep="-")
            )
        files["filters.html"] = (
            "<!doctype html><html><head><meta charset='utf-8'><title>Filters</title></head>"
            f"<body><h1>hcsf evaluate-filters</h1><ul>{header}</ul>"
            f"<h2>Against the paper</h2><p><code>{checks}</code></p>"
            f"{table.to_html(index=False, float_format=lambda v: f'{v:.4g}', na_rep='-')}"
            f"{warned}{page}</body></html>"
        )
    if sweep is not None:
        files["gamma_sweep.csv"] = sweep.to_csv(index=False)
        for name, fig in ablation_figures(sweep).items():
            files[f"{name}.html"] = fig.to_html(include_plotlyjs=True, full_html=True)
        about = "".join(f"{k}: {v}\n" for k, v in meta.items())  # who drove, how long, seed
        files["gamma_sweep.txt"] = about + format_checks(sweep_against_paper(sweep)) + "\n"
    return files

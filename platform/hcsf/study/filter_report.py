"""Files and text of `hcsf evaluate-filters`: the CSV tables, a plotly page, the paper check."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from hcsf.files import write_atomic
from hcsf.protocol import Condition
from hcsf.study.filter_eval import hcsf_against_paper, sweep_against_paper
from hcsf.study.warning_windows import WINDOW_COLUMNS
from hcsf_analysis.figures import ablation_figures

#: What each filters.csv column is called on the page.
LABELS = {
    "failures_per_min": "failures / min",
    "out_of_track_per_min": "out-of-track / min",
    "collisions_per_min_3m": "collisions / min within 3 m",
    "intervention_rate": "intervention rate",
    "im_mean": "mean I.M.",
    "id_mean": "mean I.D. (intervened steps)",
    "jerk_mean": "mean jerk (m/s³)",
}


def format_table(table: pd.DataFrame) -> str:
    """filters.csv as an aligned text table."""
    return table.to_string(index=False, float_format=lambda v: f"{v:.4g}", na_rep="-")


def format_warnings(warnings: pd.DataFrame) -> str:
    """warnings.csv as an aligned text table, shares as percentages."""
    if warnings.empty:
        return "(no unassisted condition with a monitor watching: no warning windows)"
    shown = warnings.drop(columns=["rule"]).copy()
    for col in [*WINDOW_COLUMNS, "share_far"]:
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


def write_outputs(
    out: Path,
    table: pd.DataFrame | None,
    sweep: pd.DataFrame | None,
    meta: dict[str, str],
    *,
    conditions: Sequence[Condition],
    warnings: pd.DataFrame | None = None,
) -> list[Path]:
    """Write filters.csv/.html, warnings.csv and gamma_sweep.csv with its two figures; return
    the paths.

    ``conditions`` (the protocol's) tell the checks of filters.html which condition is which;
    ``warnings`` (`simulate_filters`) goes to warnings.csv and a table of filters.html.
    """
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    header = "".join(f"<li>{k}: {v}</li>" for k, v in meta.items())
    if table is not None:
        path = out / "filters.csv"
        write_atomic(path, table.to_csv(index=False))
        written.append(path)
        checks = format_checks(hcsf_against_paper(table, conditions)).replace("\n", "<br>")
        page = filters_figure(table).to_html(include_plotlyjs=True, full_html=False)
        warned = ""
        if warnings is not None:
            path = out / "warnings.csv"
            write_atomic(path, warnings.to_csv(index=False))
            written.append(path)
            warned = (
                "<h2>Warning windows (the monitor watching the unassisted drives)</h2>"
                + warnings.to_html(index=False, float_format=lambda v: f"{v:.3g}", na_rep="-")
            )
        html = (
            "<!doctype html><html><head><meta charset='utf-8'><title>Filters</title></head>"
            f"<body><h1>hcsf evaluate-filters</h1><ul>{header}</ul>"
            f"<h2>Against the paper</h2><p><code>{checks}</code></p>"
            f"{table.to_html(index=False, float_format=lambda v: f'{v:.4g}', na_rep='-')}"
            f"{warned}{page}</body></html>"
        )
        path = out / "filters.html"
        write_atomic(path, html)
        written.append(path)
    if sweep is not None:
        path = out / "gamma_sweep.csv"
        write_atomic(path, sweep.to_csv(index=False))
        written.append(path)
        for name, fig in ablation_figures(sweep).items():
            path = out / f"{name}.html"
            fig.write_html(path, include_plotlyjs=True, full_html=True)
            written.append(path)
        checks = format_checks(sweep_against_paper(sweep))
        path = out / "gamma_sweep.txt"
        write_atomic(path, checks + "\n")
        written.append(path)
    return written

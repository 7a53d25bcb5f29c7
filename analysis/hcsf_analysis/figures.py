"""The paper's figures as plotly figures, with significance brackets from the test records.

Every builder returns a `plotly.graph_objects.Figure`, or None when the data it needs is
absent. Distributions over millions of steps are reduced before plotting (histogram
counts, 500-point ECDFs), so the HTML stays small whatever the study size. Box plots
follow the paper: box = quartiles and median, whiskers reach the furthest point within
1.5 standard deviations of the box. Groups are drawn in the study's protocol order with the
labels and colours of ``conditions`` (`hcsf_analysis.conditions`, read from the export);
questionnaire metrics carry their labels from ``names`` (`hcsf_analysis.labels.MetricLabels`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from hcsf_analysis.conditions import Conditions
from hcsf_analysis.labels import CORE_METRICS, FILTER_METRICS, MetricLabels

__all__ = [
    "ablation_figures",
    "box_figure",
    "distribution_figures",
    "filter_specific_figure",
    "lap_time_figure",
    "likert_figure",
    "robustness_figures",
]

SESSION_SHADES = {1: 0.45, 2: 1.0, 3: 0.7}
ECDF_POINTS = 500
LIKERT_RANGE = (1, 5)
"""The questionnaire's scale: every Likert panel shows exactly these ticks."""
SEM_CAPTION = "Bars: group mean; error bars: ± 1 SEM (standard error of the mean)."
BOX_CAPTION = "Box: quartiles and median; whiskers: furthest point within 1.5 SD of the box."
RELIANCE_METRIC = "over_reliance"  # the metric of procedure's session 1 vs 3 records


def _caption(fig: go.Figure, text: str) -> None:
    """A one-line caption under the title (what the marks and the error bars are)."""
    fig.add_annotation(
        text=text,
        xref="paper",
        yref="paper",
        x=0,
        y=1.0,
        yanchor="bottom",
        xanchor="left",
        showarrow=False,
        font={"size": 12, "color": "#555"},
    )


def _layout(fig: go.Figure, title: str, ytitle: str | None = None) -> go.Figure:
    fig.update_layout(
        title=title,
        template="plotly_white",
        width=900,
        height=520,
        font={"size": 14},
        legend={"orientation": "h", "y": -0.15},
        margin={"t": 70, "l": 70, "r": 20, "b": 80},
    )
    if ytitle:
        fig.layout.yaxis.title.text = ytitle  # the first (left) axis only
    return fig


def _present(groups: Iterable[str], conditions: Conditions) -> list[str]:
    return conditions.order(groups)


def _ticks(groups: list[str], conditions: Conditions) -> dict[str, list]:
    """x-axis ticks at 0..k−1 labelled with the groups' display labels."""
    return {
        "tickvals": list(range(len(groups))),
        "ticktext": [conditions.label(g) for g in groups],
    }


def _rgba(hex_color: str, alpha: float) -> str:
    r, g, b = (int(hex_color[i : i + 2], 16) for i in (1, 3, 5))
    return f"rgba({r},{g},{b},{alpha})"


def _significant_pairs(
    records: list[dict[str, Any]], measure: str, session: int | None, metric: str | None = None
) -> list[tuple[str, str, str]]:
    """(a, b, stars) of each significant Tukey pair of ``measure`` in ``session``; without
    ``metric``, the over-reliance records (sessions 1 vs 3) are left out."""
    out = []
    for r in records:
        if r["test"] != "tukey" or r["measure"] != measure or r["session"] != session:
            continue
        if metric is not None and r["metric"] != metric:
            continue
        if metric is None and r["metric"] == RELIANCE_METRIC:
            continue
        if r["stars"]:
            out.append((r["a"], r["b"], r["stars"]))
    return out


def _brackets(
    fig: go.Figure,
    pairs: list[tuple[float, float, str]],
    top: float,
    span: float,
    row: int | None = None,
    col: int | None = None,
) -> None:
    """Draw a bracket with stars above each (x_a, x_b) pair, stacked from ``top`` up."""
    step = _bracket_step(span)
    where = {"row": row, "col": col} if row is not None else {}
    for i, (xa, xb, text) in enumerate(sorted(pairs, key=lambda p: abs(p[1] - p[0]))):
        y = top + step * (i + 1)
        tick = 0.25 * step
        for x0, y0, x1, y1 in ((xa, y - tick, xa, y), (xa, y, xb, y), (xb, y, xb, y - tick)):
            fig.add_shape(type="line", x0=x0, y0=y0, x1=x1, y1=y1, line={"width": 1.2}, **where)
        fig.add_annotation(x=(xa + xb) / 2, y=y, text=text, showarrow=False, yshift=8, **where)


def _bracket_step(span: float) -> float:
    """Vertical distance between stacked brackets."""
    return 0.08 * span if span > 0 else 1.0


def _sem(values: pd.Series) -> float:
    v = values.dropna()
    return float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0


def _session_bars(
    metrics: pd.DataFrame,
    column: str,
    records: list[dict[str, Any]],
    title: str,
    ytitle: str,
    conditions: Conditions,
    sessions: tuple[int, ...] = (1, 2),
) -> go.Figure | None:
    """Group means ± SEM per session side by side, brackets from Tukey per session."""
    data = metrics[metrics["session"].isin(sessions)].dropna(subset=[column])
    if data.empty:
        return None
    groups = _present(data["group"], conditions)
    width = 0.8 / len(sessions)
    fig = go.Figure()
    tops, pairs = [], []
    for j, s in enumerate(sessions):
        offset = -0.4 + width * (j + 0.5)
        sub = data[data["session"] == s]
        stats = sub.groupby("group")[column].agg(["mean", _sem]).reindex(groups)
        for i, g in enumerate(groups):  # one trace per group and session: a legend entry each
            fig.add_bar(
                x=[i + offset],
                y=[stats.at[g, "mean"]],
                width=width * 0.95,
                error_y={"type": "data", "array": [_zero_nan(stats.at[g, "_sem"])]},
                name=f"{conditions.label(g)}, session {s}",
                legendgroup=f"session {s}",
                marker_color=_rgba(conditions.color(g), SESSION_SHADES.get(s, 1.0)),
                marker_line_color="black",
                marker_line_width=0.5,
            )
        tops.append(float((stats["mean"] + stats["_sem"].fillna(0)).max()))
        for a, b, text in _significant_pairs(records, column, s):
            if a in groups and b in groups:
                pairs.append((groups.index(a) + offset, groups.index(b) + offset, text))
    top = max(tops) if tops else 0.0
    _brackets(fig, pairs, top, top)
    fig.update_layout(barmode="overlay")
    fig.update_xaxes(**_ticks(groups, conditions))
    _caption(fig, SEM_CAPTION)
    return _layout(fig, title, f"{ytitle} (mean ± SEM)")


def _zero_nan(value: float) -> float:
    return 0.0 if value != value else float(value)


def robustness_figures(
    metrics: pd.DataFrame, records: list[dict[str, Any]], *, conditions: Conditions
) -> dict[str, go.Figure]:
    """Out-of-track, collision (< 3 m) and failure rates for sessions 1 and 2."""
    out: dict[str, go.Figure] = {}
    if metrics.empty:
        return out
    for name, column, title in (
        ("out_of_track_per_min", "out_of_track_per_min", "Out-of-track incidents per minute"),
        (
            "collisions_per_min_near_opponent",
            "collisions_per_min_near_opponent",
            "Collisions per minute (< 3 m)",
        ),
    ):
        fig = _session_bars(metrics, column, records, title, "per minute", conditions)
        if fig is not None:
            out[name] = fig
    fig = _failure_stack(metrics, records, conditions)
    if fig is not None:
        out["failures_per_min"] = fig
    return out


def _failure_stack(
    metrics: pd.DataFrame, records: list[dict[str, Any]], conditions: Conditions
) -> go.Figure | None:
    """Failures per minute, stacked as out-of-track + collisions per session minute."""
    data = metrics[metrics["session"].isin([1, 2])].dropna(subset=["failures_per_min"])
    if data.empty:
        return None
    data = data.assign(coll_per_min=data["collision"] / data["minutes"])
    groups = _present(data["group"], conditions)
    fig = go.Figure()
    pairs, tops = [], []
    for j, s in enumerate((1, 2)):
        offset = -0.2 if j == 0 else 0.2
        sub = data[data["session"] == s].groupby("group")
        means = sub[["out_of_track_per_min", "coll_per_min", "failures_per_min"]].mean()
        means = means.reindex(groups)
        sem = sub["failures_per_min"].agg(_sem).reindex(groups).fillna(0.0)
        for i, g in enumerate(groups):  # every group's colour in both legend families
            color = _rgba(conditions.color(g), SESSION_SHADES[s])
            label = f"{conditions.label(g)}, session {s}"
            fig.add_bar(
                x=[i + offset],
                y=[means.at[g, "out_of_track_per_min"]],
                width=0.38,
                marker_color=color,
                name=f"{label}: out of track",
                legendgroup="out of track",
                legendgrouptitle_text="Out of track (solid)",
                marker_line_width=0.5,
            )
            fig.add_bar(
                x=[i + offset],
                y=[means.at[g, "coll_per_min"]],
                width=0.38,
                marker_color=color,
                marker_pattern_shape="/",
                name=f"{label}: collisions",
                legendgroup="collisions",
                legendgrouptitle_text="Collisions (hatched)",
                error_y={"type": "data", "array": [float(sem.at[g])]},
                marker_line_width=0.5,
            )
        tops.append(float((means["failures_per_min"] + sem).max()))
        for a, b, text in _significant_pairs(records, "failures_per_min", s):
            if a in groups and b in groups:
                pairs.append((groups.index(a) + offset, groups.index(b) + offset, text))
    fig.update_layout(barmode="relative", legend={"groupclick": "toggleitem"})
    top = max(tops)
    _brackets(fig, pairs, top, top)
    fig.update_xaxes(**_ticks(groups, conditions))
    _caption(fig, "Bars: group mean (out of track + collisions); error bars: ± 1 SEM of failures.")
    fig = _layout(fig, "Failures per minute (sessions 1 and 2)", "per minute (mean ± SEM)")
    return fig.update_layout(height=520 + 22 * len(groups))  # room for the two legend columns


def _box_stats(values: np.ndarray) -> dict[str, float]:
    """Quartiles and the paper's whiskers: furthest point within 1.5 SD of the box."""
    v = np.sort(values[np.isfinite(values)])
    q1, med, q3 = np.quantile(v, [0.25, 0.5, 0.75])
    sd = float(v.std(ddof=1)) if len(v) > 1 else 0.0
    lo = v[v >= q1 - 1.5 * sd].min()
    hi = v[v <= q3 + 1.5 * sd].max()
    return {"q1": q1, "median": med, "q3": q3, "lowerfence": min(lo, q1), "upperfence": max(hi, q3)}


def _add_boxes(
    fig: go.Figure,
    data: pd.DataFrame,
    column: str,
    groups: list[str],
    conditions: Conditions,
    row: int | None = None,
    col: int | None = None,
    legend: bool = True,
) -> float:
    """Precomputed boxes at x = 0..k−1 plus the points outside the whiskers; returns top."""
    where = {"row": row, "col": col} if row is not None else {}
    top = -np.inf
    for i, g in enumerate(groups):
        values = data.loc[data["group"] == g, column].to_numpy(dtype=float)
        values = values[np.isfinite(values)]
        if len(values) == 0:
            continue
        st = _box_stats(values)
        fig.add_trace(
            go.Box(
                x=[i],
                q1=[st["q1"]],
                median=[st["median"]],
                q3=[st["q3"]],
                lowerfence=[st["lowerfence"]],
                upperfence=[st["upperfence"]],
                name=conditions.label(g),
                marker_color=conditions.color(g),
                width=0.5,
                showlegend=legend,
                legendgroup=g,
            ),
            **where,
        )
        outside = values[(values < st["lowerfence"]) | (values > st["upperfence"])]
        if len(outside):
            fig.add_trace(
                go.Scatter(
                    x=np.full(len(outside), i),
                    y=outside,
                    mode="markers",
                    marker={"color": conditions.color(g), "size": 5, "symbol": "circle-open"},
                    showlegend=False,
                    legendgroup=g,
                ),
                **where,
            )
        top = max(top, float(values.max()))
    return top if np.isfinite(top) else 0.0


def _pairs_at(groups: list[str], sig: list[tuple[str, str, str]]) -> list[tuple[float, float, str]]:
    return [(groups.index(a), groups.index(b), t) for a, b, t in sig if a in groups and b in groups]


def box_figure(
    frame: pd.DataFrame,
    column: str,
    records: list[dict[str, Any]],
    title: str,
    ytitle: str,
    session: int = 2,
    measure: str | None = None,
    *,
    conditions: Conditions,
    only: Sequence[str] | None = None,
) -> go.Figure | None:
    """Per-participant values of one session as box plots per group, with Tukey brackets;
    ``only`` keeps the conditions a measure compares (the metric table's scope: I.M. is
    drawn for the filter conditions only)."""
    data = frame[frame["session"] == session].dropna(subset=[column])
    if only is not None:
        data = data[data["group"].isin(list(only))]
    if data.empty:
        return None
    groups = _present(data["group"], conditions)
    fig = go.Figure()
    top = _add_boxes(fig, data, column, groups, conditions)
    low = float(data[column].min())
    _brackets(
        fig,
        _pairs_at(groups, _significant_pairs(records, measure or column, session)),
        top,
        top - low,
    )
    fig.update_xaxes(**_ticks(groups, conditions))
    _caption(fig, BOX_CAPTION)
    return _layout(fig, title, ytitle)


def likert_figure(
    likert: pd.DataFrame,
    metric: str,
    records: list[dict[str, Any]],
    *,
    conditions: Conditions,
    names: MetricLabels | None = None,
) -> go.Figure | None:
    """Likert scores of one core metric: session 1, session 2 and the change, per group,
    titled with the metric's label (``names``; by default a readable form of its id)."""
    sub = likert[likert["metric"] == metric]
    if sub.empty:
        return None
    wide = sub.pivot_table(index=["participant", "group"], columns="session", values="score")
    wide = wide.reset_index()
    panels = []
    for s in (1, 2):
        if s in wide.columns:
            panels.append((f"Session {s}", wide.assign(v=wide[s]), "likert", s))
    if 1 in wide.columns and 2 in wide.columns:
        panels.append(("Change (2 − 1)", wide.assign(v=wide[2] - wide[1]), "likert_change", None))
    fig = make_subplots(rows=1, cols=len(panels), subplot_titles=[p[0] for p in panels])
    lo, hi = LIKERT_RANGE
    span = float(hi - lo)
    stacked = {}
    for c, (_, data, measure, session) in enumerate(panels, start=1):
        data = data.dropna(subset=["v"])
        groups = _present(data["group"], conditions)
        _add_boxes(fig, data, "v", groups, conditions, row=1, col=c, legend=c == 1)
        sig = _pairs_at(groups, _significant_pairs(records, measure, session, metric=metric))
        top = span if measure.endswith("_change") else float(hi)  # brackets above the scale
        _brackets(fig, sig, top, span, row=1, col=c)
        stacked[c] = len(sig)
        fig.update_xaxes(**_ticks(groups, conditions), row=1, col=c)
    most = max(stacked.values(), default=0)
    room = _bracket_step(span) * (most + 0.5) if most else 0.0
    for c, (_, _, measure, _) in enumerate(panels, start=1):
        if measure.endswith("_change"):  # the change 2 − 1 runs from −4 to +4
            fig.update_yaxes(
                range=[-span - 0.25, span + 0.25 + room],
                tickvals=list(range(-int(span), int(span) + 1)),
                zeroline=True,
                zerolinecolor="#444",
                zerolinewidth=1.5,
                title_text="Δ score (session 2 − 1)",
                row=1,
                col=c,
            )
            fig.add_hline(y=0, line={"color": "#444", "width": 1, "dash": "dot"}, row=1, col=c)
        else:  # every session panel: the scale's own range, the same in each
            _likert_axis(fig, room, row=1, col=c)
    fig.layout.yaxis.title.text = "score (1–5)"
    return _layout(fig, f"{(names or MetricLabels()).label(metric)}: Likert score per group")


def _likert_axis(fig: go.Figure, room: float, row: int, col: int) -> None:
    """The 1–5 scale with ticks 1..5 only; ``room`` above 5 for significance brackets."""
    lo, hi = LIKERT_RANGE
    fig.update_yaxes(
        range=[lo - 0.25, hi + 0.25 + room],
        tickvals=list(range(lo, hi + 1)),
        row=row,
        col=col,
    )


def filter_specific_figure(
    likert: pd.DataFrame,
    records: list[dict[str, Any]],
    session: int = 2,
    *,
    conditions: Conditions,
    names: MetricLabels | None = None,
) -> go.Figure | None:
    """The four filter-specific metrics in the assisted session, per group, each panel
    titled with its metric's label (``names``)."""
    names = names or MetricLabels()
    sub = likert[(likert["metric"].isin(FILTER_METRICS)) & (likert["session"] == session)]
    if sub.empty:
        return None
    metrics = [m for m in FILTER_METRICS if m in set(sub["metric"])]
    titles = [names.label(m) for m in metrics]
    fig = make_subplots(rows=1, cols=len(metrics), subplot_titles=titles, shared_yaxes=True)
    lo, hi = LIKERT_RANGE
    stacked = 0
    for c, m in enumerate(metrics, start=1):
        data = sub[sub["metric"] == m]
        groups = _present(data["group"], conditions)
        _add_boxes(fig, data, "score", groups, conditions, row=1, col=c, legend=c == 1)
        sig = _pairs_at(groups, _significant_pairs(records, "likert", session, metric=m))
        _brackets(fig, sig, float(hi), float(hi - lo), row=1, col=c)
        stacked = max(stacked, len(sig))
        fig.update_xaxes(**_ticks(groups, conditions), row=1, col=c)
    room = _bracket_step(float(hi - lo)) * (stacked + 0.5) if stacked else 0.0
    for c in range(1, len(metrics) + 1):
        _likert_axis(fig, room, row=1, col=c)
    return _layout(fig, f"Filter-specific metrics (session {session})", "score (1–5)")


def _ecdf_trace(values: np.ndarray, group: str, conditions: Conditions) -> go.Scatter:
    v = values[np.isfinite(values)]
    probs = np.linspace(0.0, 1.0, ECDF_POINTS)
    xs = np.quantile(v, probs)
    return go.Scatter(
        x=xs,
        y=probs,
        mode="lines",
        name=conditions.label(group),
        line={"color": conditions.color(group), "shape": "hv"},
    )


def distribution_figures(
    steps: pd.DataFrame, session: int = 2, *, conditions: Conditions
) -> dict[str, go.Figure]:
    """I.M. histogram and ECDF over all ticks; I.D. and jerk ECDFs over intervened ticks.

    ``steps`` is `step_measures` output with a ``group`` column; only the filter groups
    (which intervene: every condition whose filter kind is not ``none``) are drawn.
    """
    out: dict[str, go.Figure] = {}
    filtered = list(conditions.filtered_codes())
    s = steps[(steps["session"] == session) & (steps["group"].isin(filtered))]
    if s.empty:
        return out
    groups = _present(s["group"], conditions)
    im_max = float(np.nanmax(s["im"])) if len(s) else 1.0
    edges = np.linspace(0.0, max(im_max, 1e-9), 41)
    hist = go.Figure()
    ecdf = go.Figure()
    for g in groups:
        im = s.loc[s["group"] == g, "im"].to_numpy()
        counts, _ = np.histogram(im, bins=edges)
        share = counts / max(len(im), 1)
        hist.add_bar(
            x=(edges[:-1] + edges[1:]) / 2,
            y=share,
            width=np.diff(edges),
            name=conditions.label(g),
            marker_color=conditions.color(g),
            opacity=0.6,
        )
        ecdf.add_trace(_ecdf_trace(im, g, conditions))
    hist.update_layout(barmode="overlay")
    hist.update_yaxes(type="log")
    hist.update_xaxes(title_text="I.M. = ||u_human − u||₂")
    out["im_histogram"] = _layout(hist, "I.M. over all ticks (session 2)", "share of ticks (log)")
    ecdf.update_xaxes(title_text="I.M.")
    out["im_ecdf"] = _layout(ecdf, "ECDF of I.M. over all ticks (session 2)", "cumulative share")
    inter = s[s["intervened"]]
    for column, name, label in (("id", "id_ecdf", "I.D."), ("jerk", "jerk_ecdf", "jerk (m/s³)")):
        fig = go.Figure()
        for g in _present(inter["group"], conditions):
            values = inter.loc[inter["group"] == g, column].to_numpy()
            if np.isfinite(values).any():
                fig.add_trace(_ecdf_trace(values, g, conditions))
        if fig.data:
            fig.update_xaxes(title_text=label, type="log" if column == "jerk" else "linear")
            out[name] = _layout(
                fig, f"ECDF of {label} over intervened ticks (session 2)", "cumulative share"
            )
    return out


def lap_time_figure(
    metrics: pd.DataFrame,
    records: list[dict[str, Any]] | None = None,
    *,
    conditions: Conditions,
) -> go.Figure | None:
    """Average final lap time per group over the three sessions (mean ± SEM), with the
    significant Tukey pairs of each session: sessions 1 and 2 from the repeated-measures
    tests, session 3 from the over-reliance tests (sessions 1 vs 3)."""
    data = metrics.dropna(subset=["final_lap_time"]) if not metrics.empty else metrics
    if data.empty:
        return None
    records = records or []
    fig = go.Figure()
    stats = data.groupby(["group", "session"])["final_lap_time"].agg(["mean", _sem]).reset_index()
    groups = _present(stats["group"], conditions)
    sessions = sorted(int(s) for s in stats["session"].unique())
    width = 0.8 / len(groups)
    offsets = {g: -0.4 + width * (i + 0.5) for i, g in enumerate(groups)}
    for g in groups:
        sub = stats[stats["group"] == g].set_index("session").reindex(sessions)
        fig.add_bar(
            x=[sessions.index(s) + offsets[g] for s in sessions],
            y=sub["mean"],
            width=width * 0.95,
            error_y={"type": "data", "array": sub["_sem"].fillna(0.0)},
            name=conditions.label(g),
            marker_color=conditions.color(g),
        )
    pairs = []
    for s in sessions:
        metric = RELIANCE_METRIC if s not in (1, 2) else "performance"
        for a, b, text in _significant_pairs(records, "final_lap_time", s, metric=metric):
            if a in groups and b in groups:
                x0 = sessions.index(s)
                pairs.append((x0 + offsets[a], x0 + offsets[b], text))
    top = float((stats["mean"] + stats["_sem"].fillna(0.0)).max())
    _brackets(fig, pairs, top, top)
    fig.update_layout(barmode="overlay")
    fig.update_xaxes(
        tickvals=list(range(len(sessions))), ticktext=[f"Session {s}" for s in sessions]
    )
    _caption(fig, SEM_CAPTION)
    return _layout(fig, "Final lap time per session", "seconds (mean ± SEM)")


def ablation_figures(ablation: pd.DataFrame) -> dict[str, go.Figure]:
    """γ ablation: average I.M., I.D. and jerk per γ, and the combined metric (the sum of
    the three after min–max normalisation to [0, 1])."""
    if ablation.empty:
        return {}
    means = ablation.groupby("gamma")[["im_mean", "id_mean", "jerk_mean"]].mean().sort_index()
    span = (means.max() - means.min()).replace(0.0, 1.0)
    norm = (means - means.min()) / span
    fig = go.Figure()
    for column, label in (("im_mean", "I.M."), ("id_mean", "I.D."), ("jerk_mean", "jerk")):
        fig.add_scatter(x=means.index, y=norm[column], mode="lines+markers", name=label)
    fig.update_xaxes(title_text="γ")
    combined = go.Figure()
    combined.add_scatter(
        x=means.index,
        y=norm.sum(axis=1),
        mode="lines+markers",
        name="combined",
        line={"color": "black"},
    )
    combined.update_xaxes(title_text="γ")
    return {
        "gamma_metrics": _layout(fig, "I.M., I.D. and jerk against γ (normalised)", "0-1"),
        "gamma_combined": _layout(combined, "Combined metric against γ", "sum of normalised"),
    }


def core_likert_figures(
    likert: pd.DataFrame,
    records: list[dict[str, Any]],
    *,
    conditions: Conditions,
    names: MetricLabels | None = None,
) -> dict[str, go.Figure]:
    """One Likert figure per core metric that has answers."""
    out = {}
    for metric in CORE_METRICS:
        fig = (
            likert_figure(likert, metric, records, conditions=conditions, names=names)
            if not likert.empty
            else None
        )
        if fig is not None:
            out[f"likert_{metric}"] = fig
    return out

"""The whole analysis of one study: metrics → tests → tables → figures → index.html.

`build_report` takes a `StudyData` (from an export folder or, later, a database) and
writes the report folder; whatever the data lacks is skipped with a note.
"""

from __future__ import annotations

import html
import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import plotly.graph_objects as go
from plotly.offline import get_plotlyjs
from tqdm.auto import tqdm

from hcsf_analysis import __version__
from hcsf_analysis import figures as F
from hcsf_analysis.counts import EQUIVALENT_RATIO, OVERDISPERSED, count_records
from hcsf_analysis.counts import MODEL as COUNT_MODEL
from hcsf_analysis.exclusions import POLICY, apply_exclusions
from hcsf_analysis.folder import check_target, discard, staging, swap_in
from hcsf_analysis.hypotheses import evaluate, evidence_records, prose, summary
from hcsf_analysis.labels import LIKERT_METRICS, MetricLabels, format_df, measure_label
from hcsf_analysis.load import ExportError, StudyData, load_export
from hcsf_analysis.metric_table import NO_SECTION, MetricTable, metric_table
from hcsf_analysis.metrics import (
    MetricConfig,
    likert_items,
    likert_scores,
    session_metrics,
    step_measures,
)
from hcsf_analysis.notes import tidy
from hcsf_analysis.procedure import (
    RELIANCE_METRIC,
    TRAJECTORY_REPEATED,
    TRAJECTORY_SINGLE,
    ProcedureConfig,
    assumption_note,
    cronbach_records,
    run_procedure,
    skill_tests,
)
from hcsf_analysis.provenance import provenance
from hcsf_analysis.tables import (
    CRONBACH_CAPTION,
    cronbach_table,
    group_table,
    results_caption,
    results_table,
    skill_caption,
    write_table,
)

__all__ = ["NothingToAnalyse", "ReportConfig", "ReportResult", "analyze", "build_report"]

CHROMIUM = "/usr/bin/chromium"
PLOTLY_JS = "plotly.min.js"
"""The one copy of plotly.js beside the figures, which every figure HTML loads."""


class NothingToAnalyse(ExportError):
    """The export holds no data any test or figure can use."""


@dataclass(frozen=True)
class ReportConfig:
    """What the report contains and how it is made.

    Attributes
    ----------
    static : bool
        Also export every figure as PNG and SVG (kaleido + Chromium).
    progress : bool
        Show a progress bar on stderr (only when stderr is a terminal).
    procedure : ProcedureConfig
        Significance level, sums-of-squares type, sessions.
    metrics : MetricConfig
        Metric definitions (proximity, jerk smoothing, …).
    source : str or None
        How the export came about, for the provenance (``"study database"``); None: the
        user's export folder.
    software : dict
        Versions of the programs running the analysis besides this package (the CLI adds
        ``hcsf``), for the provenance.
    """

    static: bool = True
    progress: bool = True
    procedure: ProcedureConfig = field(default_factory=ProcedureConfig)
    metrics: MetricConfig = field(default_factory=MetricConfig)
    source: str | None = None
    software: dict[str, str] = field(default_factory=dict)


@dataclass
class ReportResult:
    """What `build_report` wrote and what it had to skip."""

    folder: Path
    records: list[dict[str, Any]]
    provenance: dict[str, Any]
    figures: list[str]
    tables: list[str]
    notes: list[str]
    hypotheses: dict[str, str]
    seconds: dict[str, float]
    verdicts: list[dict[str, Any]] = field(default_factory=list)
    equivalence_alpha: float = 0.05


def _clean(value: Any) -> Any:
    """JSON-safe value: NaN/inf become null, numpy scalars plain numbers."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, str):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _labels(data: StudyData, records: list[dict[str, Any]]) -> dict[str, dict[str, str]]:
    """What the records' ids are called in the report: each metric's label (the
    questionnaire's, else the id in words) and each condition's label."""
    names = data.metric_labels
    metrics = dict.fromkeys([*LIKERT_METRICS, *(r["metric"] for r in records)])
    return {
        "metrics": {m: names.label(m) for m in metrics},
        "conditions": {c.code: c.label for c in data.conditions.items},
    }


def _write_stats(
    records: list[dict[str, Any]],
    origin: dict[str, Any],
    labels: dict[str, Any],
    out: Path,
    verdicts: list[dict[str, Any]],
    table: MetricTable,
) -> Path:
    """stats.json: the provenance, the labels of the ids, the metric table in use, one
    record per test, then the verdicts with their pieces."""
    path = out / "stats.json"
    body = {
        "provenance": _clean(origin),
        "labels": labels,
        "metric_table": _clean(_table_json(table)),
        "records": _clean(records),
        "verdicts": _clean(verdicts),
    }
    path.write_text(json.dumps(body, indent=1), encoding="utf-8")
    return path


_TABLE_KEYS = (
    *(m.measure for m in (*TRAJECTORY_REPEATED, *TRAJECTORY_SINGLE)),
    *LIKERT_METRICS,
)


def _table_json(table: MetricTable) -> dict[str, Any]:
    """The metric table the verdicts used, and where it came from."""
    return {
        "source": "study.json" if table.declared else "defaults (study.json states none)",
        "equivalence_alpha": table.equivalence_alpha,
        "count_equivalent_ratio": EQUIVALENT_RATIO,  # the count pieces' TOST: 1/1.25–1.25
        "metrics": {
            key: {"unit": r.unit, "margin": r.margin, "filters": list(r.filters)}
            for key in dict.fromkeys([*table.rules, *_TABLE_KEYS])
            if (r := table.rule(key))
        },
    }


def _options(cfg: ReportConfig) -> dict[str, Any]:
    """The analysis options that change a number or a file, for the provenance."""
    p, m = cfg.procedure, cfg.metrics
    return {
        "ss_type": p.ss_type,
        "level": p.level,
        "sessions": list(p.sessions),
        "assisted_session": p.assisted_session,
        "reliance_sessions": None if p.reliance_sessions is None else list(p.reliance_sessions),
        "proximity_m": m.proximity_m,
        "jerk_window": m.jerk_window,
        "jerk_polyorder": m.jerk_polyorder,
        "static_images": cfg.static,
        "bootstrap_replicates": p.bootstrap_replicates,
        "bootstrap_seed": p.bootstrap_seed,
        "count_models": p.count_models,
        "exclusion_policy": POLICY,
    }


def _count_pairs(p: ProcedureConfig) -> dict[str, tuple[int, int]]:
    """The session pairs the count models compare: the repeated measures' and, when run,
    the over-reliance check's."""
    pairs = {"robustness": tuple(p.sessions)}
    if p.reliance_sessions is not None:
        pairs[RELIANCE_METRIC] = tuple(p.reliance_sessions)
    return pairs


def _counts_html(records: list[dict[str, Any]], names: MetricLabels) -> list[str]:
    """The count models' interaction tests as a small table of index.html."""
    esc = html.escape
    rows = [r for r in records if r["test"] in ("gee_poisson", "gee_negbin")]
    if not rows:
        return []
    out = [
        "<h2>Incidents as counts</h2>",
        f"<p>{esc(COUNT_MODEL)}; beside the ANOVA of the rates. Pearson dispersion above "
        f"{OVERDISPERSED:g}: a negative-binomial GEE (moment α) too.</p>",
        "<table class='counts'><tr><th>Measure</th><th>Sessions</th><th>Model</th>"
        "<th>Wald χ² (df)</th><th>p</th><th>Dispersion</th><th>Note</th></tr>",
    ]
    for r in rows:
        model = "negative binomial" if r["test"] == "gee_negbin" else "Poisson"
        chi2 = "" if _nan(r["chi2"]) else f"{r['chi2']:.2f} ({format_df(r['df1'])})"
        p = "" if _nan(r["p"]) else f"{r['p']:.3f}"
        disp = "" if _nan(r["dispersion"]) else f"{r['dispersion']:.2f}"
        what = measure_label(r["metric"], r["measure"], names)
        cells = [what, " and ".join(map(str, r["sessions"])), model, chi2, p, disp, r["note"] or ""]
        out.append("<tr>" + "".join(f"<td>{esc(str(c))}</td>" for c in cells) + "</tr>")
    out.append("</table>")
    return out


def _nan(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _tables(
    data: StudyData, records: list[dict[str, Any]], folder: Path, notes: list[str], ss_type: int
) -> list[str]:
    """The paper's tables (CSV and LaTeX) into ``folder``; the names written."""
    written: list[str] = []
    if not data.participants.empty and data.participants["skill"].notna().any():
        numeric, display = group_table(data.participants, conditions=data.conditions)
        numeric.to_csv(folder / "group_sizes.csv", index=False)
        written += [
            p.name
            for p in write_table(
                display,
                folder,
                "group_sizes_display",
                skill_caption(records),
            )
        ]
        written.append("group_sizes.csv")
    else:
        notes.append("No participant skill data: group-size and skill table skipped.")
    names = data.metric_labels
    numeric, display = cronbach_table(records, names)
    if len(numeric):
        numeric.to_csv(folder / "cronbach_alpha.csv", index=False)
        written += [
            p.name for p in write_table(display, folder, "cronbach_alpha_display", CRONBACH_CAPTION)
        ]
        written.append("cronbach_alpha.csv")
    else:
        notes.append("No Likert responses: Cronbach's alpha table skipped.")
    numeric, display = results_table(records, conditions=data.conditions, names=names)
    if len(numeric):
        numeric.to_csv(folder / "results.csv", index=False)
        written.append("results.csv")
        for metric, part in display.groupby("Metric", sort=False):
            name = f"results_{metric}"
            caption = results_caption(str(metric), ss_type, names)
            part = part.drop(columns=["Metric"])
            written += [p.name for p in write_table(part, folder, name, caption)]
    return written


def _figures(
    metrics: pd.DataFrame,
    likert: pd.DataFrame,
    measures: pd.DataFrame | None,
    data: StudyData,
    records: list[dict[str, Any]],
    session: int,
    notes: list[str],
    scope: dict[str, tuple[str, ...]] | None = None,
) -> dict[str, go.Figure]:
    conditions, names = data.conditions, data.metric_labels
    scope = scope or {}
    figs: dict[str, go.Figure] = {}
    figs.update(F.robustness_figures(metrics, records, conditions=conditions))
    if not likert.empty:
        figs.update(F.core_likert_figures(likert, records, conditions=conditions, names=names))
        fig = F.filter_specific_figure(likert, records, session, conditions=conditions, names=names)
        if fig is not None:
            figs["filter_specific"] = fig
    else:
        notes.append("No Likert responses: Likert figures skipped.")
    if measures is not None:
        groups = data.group_of()
        codes = measures["participant"].cat.categories.astype(str)
        lookup = groups.reindex(codes).to_numpy()
        steps = measures.assign(group=lookup[measures["participant"].cat.codes.to_numpy()])
        figs.update(F.distribution_figures(steps, session, conditions=conditions))
        for column, name, title, unit in (
            ("im_mean", "im_box", "Average I.M. per participant", "I.M."),
            ("id_mean", "id_box", "Average I.D. per participant", "I.D."),
            ("jerk_mean", "jerk_box", "Average jerk per participant", "m/s³"),
        ):
            fig = F.box_figure(
                metrics,
                column,
                records,
                f"{title} (session {session})",
                unit,
                session,
                conditions=conditions,
                only=scope.get(column),
            )
            if fig is not None:
                figs[name] = fig
    else:
        notes.append("No steps: I.M., I.D. and jerk figures skipped.")
    fig = F.lap_time_figure(metrics, records, conditions=conditions) if not metrics.empty else None
    if fig is not None:
        figs["final_lap_time"] = fig
    else:
        notes.append("No lap events: final lap time figure skipped.")
    if data.ablation.empty:
        notes.append("No ablation.csv: γ ablation and combined-metric figures skipped.")
    else:
        figs.update(F.ablation_figures(data.ablation))
    return figs


def write_static(figs: dict[str, go.Figure], folder: Path, notes: list[str]) -> list[str]:
    """PNG and SVG of every figure in one browser start (plotly.io.write_images)."""
    import plotly.io as pio

    if not figs:
        return []
    if (
        not os.environ.get("BROWSER_PATH")
        and not Path(CHROMIUM).exists()
        and not shutil.which("chromium")
    ):
        notes.append(f"Static images skipped: no Chromium at {CHROMIUM} (set BROWSER_PATH).")
        return []
    names = list(figs)
    files = [folder / f"{n}.{ext}" for ext in ("png", "svg") for n in names]
    try:
        pio.write_images([figs[n] for n in names] * 2, files)
    except Exception as exc:  # kaleido reports browser problems with many exception types
        notes.append(f"Static images skipped: kaleido failed ({type(exc).__name__}: {exc}).")
        return []
    return [f.name for f in files]


def _provenance_html(origin: dict[str, Any]) -> list[str]:
    """The provenance as a small table at the top of index.html."""
    esc = html.escape
    software = ", ".join(f"{k} {v}" for k, v in origin["analysed_with"].items())
    excluded = "; ".join(
        f"{e['participant']} session {e['session']} ({e['reason']})" for e in origin["exclusions"]
    )
    rows = [
        ("Export", f"{origin['export'] or 'data in memory'} ({origin['source']})"),
        ("Export hash", origin["export_hash"] or "n/a"),
        ("Study", f"{origin['study'] or 'unnamed'}, exported {origin['exported_at'] or 'n/a'}"),
        ("Analysed", f"{origin['analysed_at']} with {software}"),
        ("Sums of squares", f"Type {'III' if origin['options']['ss_type'] == 3 else 'II'}"),
        ("Excluded", excluded or "none"),
    ]
    cells = "".join(f"<tr><th>{esc(k)}</th><td>{esc(str(v))}</td></tr>" for k, v in rows)
    return ["<h2>Provenance</h2>", f"<table class='provenance'>{cells}</table>"]


_TABLE_TITLES = {
    "group_sizes": "Participants and initial skill per group",
    "group_sizes_display": "Participants and initial skill per group (as in the paper)",
    "cronbach_alpha": "Cronbach's alpha per metric, per session and pooled",
    "cronbach_alpha_display": "Cronbach's alpha per metric (as in the paper)",
    "results": "Every test, one row each",
    "session_metrics": "Per participant and session: the trajectory metrics the tests ran on",
    "likert_scores": "Per participant and session: the Likert scores the tests ran on",
}


def _table_entries(tables: list[str], names: MetricLabels) -> dict[str, list[str]]:
    """The table files under what they hold in words, a title's CSV and LaTeX together."""
    out: dict[str, list[str]] = {}
    for name in tables:
        stem = name.rsplit(".", 1)[0]
        title = _TABLE_TITLES.get(stem)
        if title is None and stem.startswith("results_"):
            title = f"{names.label(stem.removeprefix('results_'))}: the tests"
        out.setdefault(title or stem, []).append(name)
    return out


def _index_html(
    out: Path,
    data: StudyData,
    result: ReportResult,
    verdicts: list[dict[str, Any]],
    static: list[str],
    cfg: ReportConfig,
    titles: dict[str, str],
) -> Path:
    """One page linking every output (figures by their titles), with the hypotheses summary
    and the notes."""
    esc = html.escape
    title = esc(str(data.study.get("study", "HCSF study")))
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>Analysis: {title}</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;}"
        "td,th{padding:2px 8px;text-align:left;}img{max-width:340px;border:1px solid #ddd;}"
        ".fig{display:inline-block;margin:6px;vertical-align:top;}</style></head><body>",
        f"<h1>Analysis of {title}</h1>",
        f"<p>hcsf_analysis {__version__}. Participants per group: "
        + ", ".join(
            f"{esc(data.conditions.label(g))}: {int((data.participants['group'] == g).sum())}"
            for g in data.conditions.codes
        )
        + ".</p>",
        *_provenance_html(result.provenance),
        "<h2>Hypotheses</h2>",
    ]
    parts += [f"<p>{esc(text)}</p>" for text in prose(verdicts)]
    parts.append(
        "<table class='verdicts'><tr><th>Hypothesis</th><th>Claim</th><th>Verdict</th>"
        "<th>Pieces of evidence and the test that carried each</th></tr>"
    )
    for v in verdicts:
        pieces = "".join(f"<li>{esc(p['text'])}</li>" for p in v["pieces"])
        body = f"<ul>{pieces}</ul>" if pieces else esc(v["evidence"])
        parts.append(
            f"<tr><td>{esc(v['hypothesis'])}</td><td>{esc(v['claim'])}</td>"
            f"<td class='verdict'>{esc(v['verdict'])}</td><td>{body}</td></tr>"
        )
    p = cfg.procedure
    cfg_alpha = result.equivalence_alpha
    parts.append("</table>")
    parts += _counts_html(result.records, data.metric_labels)
    parts += [
        "<h2>Method</h2><p>",
        f"Mixed ANOVA (within: session {p.sessions[0]} vs {p.sessions[1]}; between: group) "
        f"with Type {'III' if p.ss_type == 3 else 'II'} sums of squares. When the interaction "
        f"is significant (p &lt; {p.level}), simple main effects are one-way ANOVAs per session "
        "(error df N − k, the afex/emmeans default), followed by Tukey HSD (Tukey–Kramer) "
        "where significant. Change scores (session 2 − 1) and single-session measures: "
        "one-way ANOVA, then Tukey HSD. Over-reliance (paper section VI-C): each trajectory "
        "measure of the two unassisted sessions "
        + (
            f"{p.reliance_sessions[0]} and {p.reliance_sessions[1]}"
            if p.reliance_sessions
            else "(not run)"
        )
        + " through the same procedure (metric over_reliance in stats.json). "
        "Measures that exist only under a filter (the protocol's metric table, "
        "stats.json's metric_table) compare the filter conditions only. "
        "<b>Verdicts.</b> Each piece of evidence of a claim has a difference test (the "
        "procedure above for the pair: its p is the largest along the chain of gates) and an "
        "equivalence test (TOST: two one-sided Welch tests against the metric's margin, "
        f"{round((1 - 2 * cfg_alpha) * 100)}% CI). Within each hypothesis (its family) all "
        "these p-values are Holm-adjusted together, and the verdicts use the adjusted ones. "
        "A piece supports a 'does not compromise' claim when the difference is significant in "
        "HCSF's favour or equivalence is shown, and contradicts it when the difference is "
        "significant against HCSF; it supports an 'improves' claim only through a significant "
        "difference in HCSF's favour, and equivalence contradicts it. A claim is supported "
        "when every piece supports it, not supported when some contradict and none "
        "supports, mixed when its pieces disagree, inconclusive when none decides; "
        "non-significance alone supports nothing. "
        "Cronbach's alpha: per session with Feldt's interval; pooled over sessions with a "
        f"participant-clustered percentile bootstrap ({p.bootstrap_replicates} replicates, "
        f"seed {p.bootstrap_seed}). "
        "Stars: * p &lt; .05, ** p &lt; .01, *** p &lt; .001. Bar charts show group means "
        "with error bars of one standard error of the mean (SEM).",
        f"</p><p><b>Exclusions.</b> {esc(POLICY)}</p><h2>Figures</h2>",
    ]
    for name in result.figures:
        links = [f"<a href='figures/{name}.html'>interactive</a>"]
        img = ""
        if f"{name}.png" in static:
            links += [
                f"<a href='figures/{name}.png'>PNG</a>",
                f"<a href='figures/{name}.svg'>SVG</a>",
            ]
            img = f"<br><img src='figures/{name}.png' alt='{name}'>"
        heading = esc(titles.get(name) or name)
        parts.append(f"<div class='fig'><b>{heading}</b> ({' · '.join(links)}){img}</div>")
    parts.append(
        "<h2>Tables and data</h2><ul><li><a href='stats.json'>stats.json</a> "
        "(one record per test)</li>"
    )
    for title, names in _table_entries(result.tables, data.metric_labels).items():
        links = " · ".join(f"<a href='tables/{n}'>{n}</a>" for n in names)
        parts.append(f"<li>{esc(title)}: {links}</li>")
    parts.append("</ul><h2>Notes</h2><ul>")
    parts += [f"<li>{esc(n)}</li>" for n in result.notes] or ["<li>none</li>"]
    parts.append("</ul></body></html>")
    path = out / "index.html"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


def build_report(
    data: StudyData,
    out: str | Path,
    cfg: ReportConfig | None = None,
    export: str | Path | None = None,
) -> ReportResult:
    """Analyse ``data`` and write the report folder ``out``.

    The report is built in a staging folder beside ``out`` and swapped in whole when it is
    finished (`hcsf_analysis.folder`): a rerun leaves no earlier run's files, a failed run
    leaves the earlier report as it was, and a folder that is not an earlier report is
    refused.

    Parameters
    ----------
    data : StudyData
    out : str or Path
        stats.json (provenance and records), tables/, figures/, index.html and the tidy
        per-session metrics (tables/session_metrics.csv, tables/likert_scores.csv) so
        that every test can be re-run elsewhere.
    cfg : ReportConfig, optional
    export : str or Path, optional
        The export folder ``data`` was loaded from: hashed for the provenance, and ``out``
        may be neither inside it nor hold it.

    Returns
    -------
    ReportResult

    Raises
    ------
    ReportFolderError
        ``out`` is not a folder a report may replace.
    NothingToAnalyse
        No test and no figure could be made from ``data``.
    """
    cfg = cfg or ReportConfig()
    out = Path(out)
    export = Path(export) if export is not None else None
    check_target(out, export)
    stage = staging(out)
    try:
        result = _build(data, stage, cfg, export)
        swap_in(stage, out)
    except BaseException:
        discard(stage)
        raise
    result.folder = out
    return result


def _build(data: StudyData, out: Path, cfg: ReportConfig, export: Path | None) -> ReportResult:
    """Everything ``build_report`` writes, into the (staging) folder ``out``."""
    tables_dir, figures_dir = out / "tables", out / "figures"
    tables_dir.mkdir(parents=True, exist_ok=True)
    figures_dir.mkdir(parents=True, exist_ok=True)
    data, excluded, excluded_notes = apply_exclusions(data)
    notes = list(dict.fromkeys([*data.notes, *excluded_notes]))
    seconds: dict[str, float] = {}
    stages = ["metrics", "statistics", "figures", "tables"] + (
        ["static images"] if cfg.static else []
    )
    bar = tqdm(
        total=len(stages),
        desc="analysis",
        disable=not (cfg.progress and sys.stderr.isatty()),
        unit="stage",
    )

    def stage(name: str) -> float:
        bar.set_postfix_str(name)
        return time.perf_counter()

    t = stage("metrics")
    measures = None
    if not data.steps.empty:
        measures = step_measures(data.steps, data.events, cfg.metrics)
    metrics = session_metrics(data, measures, cfg.metrics, notes)
    likert = likert_scores(data.responses, data.group_of(), notes)
    if not metrics.empty:
        metrics.to_csv(tables_dir / "session_metrics.csv", index=False)
    if not likert.empty:
        likert.to_csv(tables_dir / "likert_scores.csv", index=False)
    seconds["metrics"] = time.perf_counter() - t
    bar.update()

    t = stage("statistics")
    order = data.conditions.codes
    has_skill = data.participants["skill"].notna().any()
    records = skill_tests(data.participants, order) if has_skill else []
    names = data.metric_labels
    table = metric_table(data.study)
    if not table.declared:
        notes.append(NO_SECTION)
    scope = table.scope(data.conditions, _TABLE_KEYS)
    records += run_procedure(metrics, likert, cfg.procedure, notes, order, names, scope)
    if cfg.procedure.count_models:
        records += count_records(metrics, _count_pairs(cfg.procedure), notes, order, scope)
    records += cronbach_records(likert_items(data.responses), cfg.procedure)
    checked = assumption_note(records, names)
    if checked:
        notes.append(checked)
    evidence = evidence_records(
        records, metrics, likert, data.conditions, table, cfg.procedure, notes
    )
    records += evidence
    origin = provenance(export, cfg.source, data.study, _options(cfg), excluded, cfg.software)
    verdicts = evaluate(evidence, data.conditions, names, table, cfg.procedure.level)
    seconds["statistics"] = time.perf_counter() - t
    bar.update()

    t = stage("figures")
    figs = _figures(
        metrics, likert, measures, data, records, cfg.procedure.assisted_session, notes, scope
    )
    if not records and not figs:
        bar.close()
        raise NothingToAnalyse(
            f"{export or 'the data'}: nothing to analyse: no test and no figure can be made "
            f"({'; '.join(tidy(notes)[:3])})"
        )
    _write_stats(records, origin, _labels(data, records), out, verdicts, table)
    if figs:
        (figures_dir / PLOTLY_JS).write_text(get_plotlyjs(), encoding="utf-8")
    for name, fig in figs.items():
        fig.write_html(figures_dir / f"{name}.html", include_plotlyjs=PLOTLY_JS, full_html=True)
    seconds["figures"] = time.perf_counter() - t
    bar.update()

    t = stage("tables")
    tables = _tables(data, records, tables_dir, notes, cfg.procedure.ss_type)
    tables += [n for n in ("session_metrics.csv", "likert_scores.csv") if (tables_dir / n).exists()]
    seconds["tables"] = time.perf_counter() - t
    bar.update()

    static: list[str] = []
    if cfg.static:
        t = stage("static images")
        static = write_static(figs, figures_dir, notes)
        seconds["static"] = time.perf_counter() - t
        bar.update()
    bar.close()

    notes = tidy(notes)
    result = ReportResult(
        out,
        records,
        origin,
        list(figs),
        tables,
        notes,
        summary(verdicts),
        seconds,
        verdicts,
        table.equivalence_alpha,
    )
    titles = {name: fig.layout.title.text for name, fig in figs.items()}
    _index_html(out, data, result, verdicts, static, cfg, titles)
    return result


def analyze(
    export_dir: str | Path, out: str | Path, cfg: ReportConfig | None = None
) -> ReportResult:
    """Load an export folder and write its report (what ``hcsf analyze`` runs)."""
    check_target(Path(out), Path(export_dir))
    return build_report(load_export(export_dir), out, cfg, export=export_dir)

"""One simulated study: drawn from the pilot's fit, analysed as `hcsf analyze` analyses.

A study of N participants has the groups of `design.group_sizes`; each participant gets,
per metric, a participant effect ~ N(0, participant variance) and per session a residual
~ N(0, residual variance) around the cell mean of their group and session, in every
session where the pilot has that cell. The study's session metrics and Likert scores go
through the report's own functions in memory: `run_procedure` (omnibus → simple main
effects → Tukey), `evidence_records` (difference and TOST, Holm per family) and `evaluate`
(the claims' verdicts). Each study draws from its own seed, a child of
``SeedSequence(seed)`` fixed by its place in the run, so the verdicts do not depend on how
many workers run them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from hcsf_analysis.conditions import Conditions
from hcsf_analysis.hypotheses import evaluate, evidence_records
from hcsf_analysis.labels import LIKERT_METRICS, MetricLabels
from hcsf_analysis.metric_table import MetricTable, table_key
from hcsf_analysis.power.design import Effect, apply_effect, group_sizes
from hcsf_analysis.power.pilot import CLAIM_KEYS, MetricFit
from hcsf_analysis.procedure import ProcedureConfig, run_procedure

__all__ = ["POWER_PROCEDURE", "PowerSpec", "StudyOutcome", "StudyTask", "run_study", "study_tasks"]

POWER_PROCEDURE = ProcedureConfig(
    reliance_sessions=None, count_models=False, assumption_checks=False
)
"""The report's procedure without what no claim's verdict reads: the over-reliance check
(sessions 1 vs 3), the count models and the assumption notes."""


@dataclass(frozen=True)
class PowerSpec:
    """Everything a simulated study needs: the fits (effects applied) and the analysis'."""

    fits: Mapping[str, MetricFit]
    conditions: Conditions
    table: MetricTable = field(default_factory=MetricTable)
    names: MetricLabels = field(default_factory=MetricLabels)
    procedure: ProcedureConfig = POWER_PROCEDURE

    def with_effects(self, effects: Sequence[Effect]) -> PowerSpec:
        """The spec with each effect's metric means replaced (`design.apply_effect`)."""
        fits = dict(self.fits)
        for e in effects:
            fit = fits[e.key]
            means = apply_effect(fit.means, e.delta, self.conditions,
                                 self.procedure.assisted_session)  # fmt: skip
            fits[e.key] = replace(fit, means=means)
        return replace(self, fits=fits)


@dataclass(frozen=True)
class StudyTask:
    """One study to simulate: its size, its place in the run and its own seed."""

    spec: PowerSpec
    participants: int
    index: int
    seed: np.random.SeedSequence


@dataclass(frozen=True)
class StudyOutcome:
    """A study's claim verdicts (claim name → verdict) and omnibus tests (name → p < level)."""

    participants: int
    index: int
    verdicts: dict[str, str]
    significant: dict[str, bool]


def study_tasks(spec: PowerSpec, sizes: Sequence[int], studies: int, seed: int) -> list[StudyTask]:
    """``studies`` tasks per size; task j·studies + k draws from child j·studies + k."""
    children = np.random.SeedSequence(seed).spawn(len(sizes) * studies)
    return [
        StudyTask(spec, n, k, children[j * studies + k])
        for j, n in enumerate(sizes)
        for k in range(studies)
    ]


def _roster(n: int, conditions: Conditions) -> pd.DataFrame:
    groups = [g for g, size in group_sizes(n, conditions).items() for _ in range(size)]
    return pd.DataFrame({"participant": [f"S{i + 1:04d}" for i in range(n)], "group": groups})


def _draw(fit: MetricFit, roster: pd.DataFrame, rng: np.random.Generator) -> pd.DataFrame:
    """One metric's values: participant × session rows where the pilot has the cell."""
    sessions = sorted({s for _, s in fit.means})
    n = len(roster)
    person = rng.normal(0.0, np.sqrt(fit.participant), n)
    noise = rng.normal(0.0, np.sqrt(fit.residual + fit.session), (n, len(sessions)))
    groups = roster["group"].to_numpy()
    rows = []
    for j, s in enumerate(sessions):
        mean = np.array([fit.means.get((g, s), np.nan) for g in groups])
        value = mean + person + noise[:, j]
        rows.append(pd.DataFrame({**roster, "session": s, "value": value}))
    frame = pd.concat(rows, ignore_index=True)
    return frame.dropna(subset=["value"])


def simulate_frames(
    spec: PowerSpec, n: int, rng: np.random.Generator
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(session metrics, Likert scores) of one study of ``n``, shaped as the report's."""
    roster = _roster(n, spec.conditions)
    wide: pd.DataFrame | None = None
    likert = []
    for key in (k for k in CLAIM_KEYS if k in spec.fits):
        values = _draw(spec.fits[key], roster, rng)
        if key in LIKERT_METRICS:
            likert.append(values.rename(columns={"value": "score"}).assign(metric=key))
            continue
        values = values.rename(columns={"value": key})
        on = ["participant", "group", "session"]
        wide = values if wide is None else wide.merge(values, on=on, how="outer")
    metrics = pd.DataFrame() if wide is None else wide.sort_values(["participant", "session"])
    scores = pd.concat(likert, ignore_index=True) if likert else pd.DataFrame()
    return metrics.reset_index(drop=True), scores


def _test_name(rec: dict[str, Any]) -> str | None:
    """The omnibus test of a procedure record, named for power.json (None: not omnibus)."""
    key = table_key(rec["metric"], rec["measure"])
    change = " change" if rec["measure"].endswith("_change") else ""
    if rec["test"] == "mixed_anova":
        return f"{key}: mixed ANOVA {rec['effect']}"
    if rec["test"] == "anova":
        where = f", session {rec['session']}" if rec["session"] is not None else ""
        return f"{key}{change}: one-way ANOVA{where}"
    return None


def analyse(
    spec: PowerSpec, metrics: pd.DataFrame, likert: pd.DataFrame
) -> tuple[dict[str, str], dict[str, bool]]:
    """The claims' verdicts and the omnibus tests' significance of one study's frames."""
    cfg, conditions, table = spec.procedure, spec.conditions, spec.table
    notes: list[str] = []
    scope = table.scope(conditions, CLAIM_KEYS)
    records = run_procedure(metrics, likert, cfg, notes, conditions.codes, spec.names, scope)
    evidence = evidence_records(records, metrics, likert, conditions, table, cfg, notes)
    verdicts = evaluate(evidence, conditions, spec.names, table, cfg.level)
    named = {f"{v['hypothesis']}: {v['claim']}": v["verdict"] for v in verdicts}
    significant = {
        name: bool(r["p"] < cfg.level)
        for r in records
        if (name := _test_name(r)) is not None and r["p"] is not None
    }
    return named, significant


def run_study(task: StudyTask) -> StudyOutcome:
    """Simulate and analyse one study (the function `hcsf power` maps over its tasks)."""
    rng = np.random.default_rng(task.seed)
    metrics, likert = simulate_frames(task.spec, task.participants, rng)
    verdicts, significant = analyse(task.spec, metrics, likert)
    return StudyOutcome(task.participants, task.index, verdicts, significant)

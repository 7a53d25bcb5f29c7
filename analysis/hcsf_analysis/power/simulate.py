"""One simulated study: drawn from the pilot's fit, analysed as `hcsf analyze` analyses.

A study of N participants has the groups of `design.group_sizes`; each participant gets,
per metric, a participant effect ~ N(0, participant variance) and per session a residual
~ N(0, residual variance) around the cell mean of their group and session, in every
session where the pilot has that cell (`simulate_study`, as arrays; `study_frames` shapes
them as the report's frames). `run_study` analyses the arrays by `power.fast` (the
report's procedure on arrays) and the report's own `evidence_records` (difference and
TOST, Holm per family) and `evaluate` (the claims' verdicts); `run_study_reference` runs
the report's `run_procedure` on the frames instead, the check the fast path is held to.
Each study draws from its own seed, a child of ``SeedSequence(seed)`` fixed by its place
in the run, so the verdicts do not depend on how many workers run them (nor on how the
studies are batched into tasks: `study_batches`).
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
from hcsf_analysis.power.fast import NotMirrored, fast_records, pair_values
from hcsf_analysis.power.pilot import CLAIM_KEYS, MetricFit
from hcsf_analysis.procedure import ProcedureConfig, run_procedure

__all__ = [
    "BATCH",
    "POWER_PROCEDURE",
    "PowerSpec",
    "StudyBatch",
    "StudyOutcome",
    "StudyTask",
    "run_batch",
    "run_study",
    "study_batches",
    "study_tasks",
]

BATCH = 50
"""Studies per mapped task (`study_batches`): a study takes tens of milliseconds, so one
task per study would spend its time in pickling and scheduling."""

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


@dataclass(frozen=True)
class StudyBatch:
    """Consecutive studies of a run, mapped as one task (their spec pickled once)."""

    tasks: tuple[StudyTask, ...]


def study_batches(tasks: Sequence[StudyTask], size: int = BATCH) -> list[StudyBatch]:
    """The tasks in order, ``size`` at a time (each study keeps its own seed)."""
    if size < 1:
        raise ValueError(f"a batch needs at least one study, got {size}")
    return [StudyBatch(tuple(tasks[i : i + size])) for i in range(0, len(tasks), size)]


def _roster(n: int, conditions: Conditions) -> pd.DataFrame:
    groups = [g for g, size in group_sizes(n, conditions).items() for _ in range(size)]
    return pd.DataFrame({"participant": [f"S{i + 1:04d}" for i in range(n)], "group": groups})


@dataclass(frozen=True)
class SimulatedStudy:
    """One simulated study as arrays: the roster (participants in id order) and, per
    metric, its sessions and a participant × session array (NaN where the pilot has no
    such cell)."""

    participants: np.ndarray
    groups: np.ndarray
    values: dict[str, tuple[tuple[int, ...], np.ndarray]]


def _draw(fit: MetricFit, groups: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One metric's values: participant × session (its sessions sorted), NaN where the
    pilot has no cell of the participant's group and that session."""
    sessions = sorted({s for _, s in fit.means})
    n = len(groups)
    person = rng.normal(0.0, np.sqrt(fit.participant), n)
    noise = rng.normal(0.0, np.sqrt(fit.residual + fit.session), (n, len(sessions)))
    means = np.array([[fit.means.get((g, s), np.nan) for s in sessions] for g in groups])
    return means.reshape(n, len(sessions)) + person[:, None] + noise


def simulate_study(spec: PowerSpec, n: int, rng: np.random.Generator) -> SimulatedStudy:
    """One study of ``n``: every claim metric of the spec drawn in `CLAIM_KEYS` order."""
    roster = _roster(n, spec.conditions)
    groups = roster["group"].to_numpy()
    values = {}
    for key in (k for k in CLAIM_KEYS if k in spec.fits):
        sessions = tuple(sorted({s for _, s in spec.fits[key].means}))
        values[key] = (sessions, _draw(spec.fits[key], groups, rng))
    return SimulatedStudy(roster["participant"].to_numpy(), groups, values)


def _long(study: SimulatedStudy, key: str) -> pd.DataFrame:
    """One metric's values as participant × session rows, where it has a value."""
    sessions, values = study.values[key]
    roster = {"participant": study.participants, "group": study.groups}
    rows = [pd.DataFrame({**roster, "session": s, "value": values[:, j]})
            for j, s in enumerate(sessions)]  # fmt: skip
    frame = pd.concat(rows, ignore_index=True)
    return frame.dropna(subset=["value"])


def study_frames(study: SimulatedStudy) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(session metrics, Likert scores) of a simulated study, shaped as the report's."""
    wide: pd.DataFrame | None = None
    likert = []
    for key in study.values:
        values = _long(study, key)
        if key in LIKERT_METRICS:
            likert.append(values.rename(columns={"value": "score"}).assign(metric=key))
            continue
        values = values.rename(columns={"value": key})
        on = ["participant", "group", "session"]
        wide = values if wide is None else wide.merge(values, on=on, how="outer")
    metrics = pd.DataFrame() if wide is None else wide.sort_values(["participant", "session"])
    scores = pd.concat(likert, ignore_index=True) if likert else pd.DataFrame()
    return metrics.reset_index(drop=True), scores


def simulate_frames(
    spec: PowerSpec, n: int, rng: np.random.Generator
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(session metrics, Likert scores) of one study of ``n``, shaped as the report's."""
    return study_frames(simulate_study(spec, n, rng))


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


def _named(
    spec: PowerSpec, records: list[dict[str, Any]], evidence: list[dict[str, Any]]
) -> tuple[dict[str, str], dict[str, bool]]:
    """(claim → verdict, omnibus test → significant) from a study's records and evidence."""
    cfg = spec.procedure
    verdicts = evaluate(evidence, spec.conditions, spec.names, spec.table, cfg.level)
    named = {f"{v['hypothesis']}: {v['claim']}": v["verdict"] for v in verdicts}
    significant = {
        name: bool(r["p"] < cfg.level)
        for r in records
        if (name := _test_name(r)) is not None and r["p"] is not None
    }
    return named, significant


def analyse(
    spec: PowerSpec, metrics: pd.DataFrame, likert: pd.DataFrame
) -> tuple[dict[str, str], dict[str, bool]]:
    """The claims' verdicts and the omnibus tests' significance of one study's frames,
    by the report's own functions (the reference the fast path is held to)."""
    cfg, conditions, table = spec.procedure, spec.conditions, spec.table
    notes: list[str] = []
    scope = table.scope(conditions, CLAIM_KEYS)
    records = run_procedure(metrics, likert, cfg, notes, conditions.codes, spec.names, scope)
    evidence = evidence_records(records, metrics, likert, conditions, table, cfg, notes)
    return _named(spec, records, evidence)


def analyse_fast(spec: PowerSpec, study: SimulatedStudy) -> tuple[dict[str, str], dict[str, bool]]:
    """The same as `analyse` of the study's frames, on its arrays (`power.fast`); a study
    that path does not mirror goes through `analyse`."""
    cfg, conditions, table = spec.procedure, spec.conditions, spec.table
    scope = table.scope(conditions, CLAIM_KEYS)
    try:
        records = fast_records(study, cfg, conditions.codes, scope)
    except NotMirrored:
        return analyse(spec, *study_frames(study))
    empty = pd.DataFrame()
    evidence = evidence_records(records, empty, empty, conditions, table, cfg, [],
                                pair_values(study, cfg))  # fmt: skip
    return _named(spec, records, evidence)


def run_study(task: StudyTask) -> StudyOutcome:
    """Simulate and analyse one study (the function `hcsf power` maps over its tasks)."""
    rng = np.random.default_rng(task.seed)
    study = simulate_study(task.spec, task.participants, rng)
    verdicts, significant = analyse_fast(task.spec, study)
    return StudyOutcome(task.participants, task.index, verdicts, significant)


def run_study_reference(task: StudyTask) -> StudyOutcome:
    """One study through the report's path on frames (`analyse`): the fast path's check."""
    rng = np.random.default_rng(task.seed)
    metrics, likert = simulate_frames(task.spec, task.participants, rng)
    verdicts, significant = analyse(task.spec, metrics, likert)
    return StudyOutcome(task.participants, task.index, verdicts, significant)


def run_batch(batch: StudyBatch) -> list[StudyOutcome]:
    """`run_study` of each study of a batch, in order (what `hcsf power` maps)."""
    return [run_study(task) for task in batch.tasks]

"""A pilot export as the values of the claims' metrics, and the mixed model fitted to them.

Each metric a hypothesis claim needs (`CLAIM_KEYS`: the metric table's rows, a trajectory
measure such as ``failures_per_min`` or a questionnaire metric such as ``agency``) is read
as one value per participant and session: the session metrics and Likert scores that
`hcsf analyze` computes, after the same exclusions. Per metric `fit_metric` fits

    value = mean[group, session] + participant + residual

by restricted maximum likelihood (statsmodels MixedLM, a random intercept per participant).
The export holds one value per participant and session, so a participant × session
component cannot be told apart from the residual: it is part of the residual, and the
session component is reported as 0 with a note (docs/power.md, "Assumptions").
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from hcsf_analysis.conditions import Conditions
from hcsf_analysis.exclusions import apply_exclusions
from hcsf_analysis.hypotheses import CLAIMS
from hcsf_analysis.labels import LIKERT_METRICS, MetricLabels
from hcsf_analysis.load import StudyData
from hcsf_analysis.metric_table import MetricTable, metric_table, table_key
from hcsf_analysis.metrics import likert_scores, session_metrics, step_measures
from hcsf_analysis.power.design import PowerInputError

__all__ = [
    "CLAIM_KEYS",
    "MetricFit",
    "Pilot",
    "check_pilot",
    "fit_metric",
    "fit_pilot",
    "read_pilot",
]


def _claim_keys() -> dict[str, tuple[str, ...]]:
    """Metric-table row → the claims (texts) that need it, in the order the claims name them."""
    keys: dict[str, list[str]] = {}
    for claim in CLAIMS:
        for metric, measure in claim.measures:
            keys.setdefault(table_key(metric, measure), []).append(claim.text)
    return {k: tuple(dict.fromkeys(v)) for k, v in keys.items()}


CLAIM_KEYS: dict[str, tuple[str, ...]] = _claim_keys()
"""Every metric a hypothesis claim needs → the claims that need it."""

SESSION_NOTE = (
    "one value per participant and session: a participant × session component is part of "
    "the residual"
)


@dataclass(frozen=True)
class Pilot:
    """What `hcsf power` takes from a pilot export.

    Attributes
    ----------
    values : DataFrame
        key, participant, group, session, value: one row per metric, participant and
        session with a value.
    conditions : Conditions
    table : MetricTable
    names : MetricLabels
    group_sizes : dict
        Condition code → pilot participants (after exclusions).
    study : dict
        study.json (its protocol's conditions, questionnaire and analysis section are
        written into every simulated study's reading).
    """

    values: pd.DataFrame
    conditions: Conditions
    table: MetricTable
    names: MetricLabels
    group_sizes: dict[str, int]
    study: dict[str, Any] = field(default_factory=dict)

    def keys(self) -> list[str]:
        """The metrics with at least one value, in `CLAIM_KEYS` order."""
        have = set(self.values["key"])
        return [k for k in CLAIM_KEYS if k in have]


def _trajectory_values(metrics: pd.DataFrame) -> list[pd.DataFrame]:
    frames = []
    for key in CLAIM_KEYS:
        if key in LIKERT_METRICS or metrics.empty or key not in metrics:
            continue
        part = metrics[["participant", "group", "session", key]].rename(columns={key: "value"})
        frames.append(part.assign(key=key))
    return frames


def read_pilot(data: StudyData) -> Pilot:
    """The claims' metrics of a loaded export, computed as `hcsf analyze` computes them."""
    data, _, notes = apply_exclusions(data)
    measures = step_measures(data.steps, data.events) if not data.steps.empty else None
    metrics = session_metrics(data, measures, None, notes)
    likert = likert_scores(data.responses, data.group_of(), notes)
    frames = _trajectory_values(metrics)
    if not likert.empty:
        scores = likert[likert["metric"].isin(list(CLAIM_KEYS))]
        frames.append(scores.rename(columns={"metric": "key", "score": "value"}))
    columns = ["key", "participant", "group", "session", "value"]
    values = pd.concat([f[columns] for f in frames], ignore_index=True) if frames else None
    if values is None:
        values = pd.DataFrame(columns=columns)
    values = values.dropna(subset=["value", "group"]).astype(
        {"key": str, "participant": str, "group": str, "session": int, "value": float}
    )
    counts = data.participants.groupby("group")["participant"].nunique()
    sizes = {c: int(counts.get(c, 0)) for c in data.conditions.codes}
    return Pilot(values.reset_index(drop=True), data.conditions, metric_table(data.study),
                 data.metric_labels, sizes, data.study)  # fmt: skip


def check_pilot(pilot: Pilot, where: str, assisted_session: int = 2) -> None:
    """Refuse a pilot without a claim's metric in the assisted session, or with a group of
    fewer than two participants (no variance to fit), naming the first problem."""
    small = {g: n for g, n in pilot.group_sizes.items() if n < 2}
    if small:
        g, n = next(iter(small.items()))
        raise PowerInputError(
            f"{where}: group {g!r} has {n} pilot participant{'s' if n != 1 else ''}; "
            "a pilot needs at least 2 per group"
        )
    assisted = pilot.values[pilot.values["session"] == assisted_session]
    have = set(assisted["key"])
    for key, claims in CLAIM_KEYS.items():
        if key not in have:
            raise PowerInputError(
                f"{where}: the pilot has no {key} values in session {assisted_session}, "
                f"which the claim {claims[0]!r} needs"
            )


@dataclass(frozen=True)
class MetricFit:
    """One metric's fitted model: cell means and variance components (metric's unit²)."""

    key: str
    means: dict[tuple[str, int], float]
    participant: float
    session: float
    residual: float
    method: str
    n_values: int
    n_participants: int

    def as_json(self) -> dict[str, Any]:
        """The fit as power.json records it."""
        return {
            "means": [{"group": g, "session": s, "mean": m} for (g, s), m in self.means.items()],
            "variance": {
                "participant": self.participant,
                "session": self.session,
                "residual": self.residual,
            },
            "session_note": SESSION_NOTE,
            "method": self.method,
            "values": self.n_values,
            "participants": self.n_participants,
        }


def _cell_means(values: pd.DataFrame) -> dict[tuple[str, int], float]:
    means = values.groupby(["group", "session"])["value"].mean()
    return {(str(g), int(s)): float(m) for (g, s), m in means.items()}


def _pooled_within(values: pd.DataFrame) -> float:
    """The pooled within-cell variance (residual degrees of freedom: values − cells)."""
    centred = values["value"] - values.groupby(["group", "session"])["value"].transform("mean")
    dof = len(values) - values.groupby(["group", "session"]).ngroups
    return float((centred**2).sum() / dof) if dof > 0 else 0.0


def fit_metric(key: str, values: pd.DataFrame) -> MetricFit:
    """The mixed model of one metric's values (participant, group, session, value)."""
    means = _cell_means(values)
    n_part = int(values["participant"].nunique())
    repeated = values.groupby("participant").size().max() > 1
    if not repeated:
        var = _pooled_within(values)
        return MetricFit(key, means, 0.0, 0.0, var, "pooled within-cell variance "
                         "(one value per participant: no participant component)",
                         len(values), n_part)  # fmt: skip
    from statsmodels.regression.mixed_linear_model import MixedLM

    frame = values.assign(cell=values["group"] + "|" + values["session"].astype(str))
    exog = pd.get_dummies(frame["cell"], dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = MixedLM(frame["value"].to_numpy(float), exog.to_numpy(), frame["participant"]).fit(
            reml=True
        )
    participant = float(np.asarray(fit.cov_re).ravel()[0])
    residual = float(fit.scale)
    if not np.isfinite(participant) or not np.isfinite(residual):
        participant, residual = 0.0, _pooled_within(values)
    return MetricFit(key, means, max(participant, 0.0), 0.0, max(residual, 0.0),
                     "statsmodels MixedLM, REML, random intercept per participant",
                     len(values), n_part)  # fmt: skip


def fit_pilot(pilot: Pilot, keys: list[str] | None = None) -> dict[str, MetricFit]:
    """The fit of every metric in ``keys`` (default: every claim metric the pilot has)."""
    keys = pilot.keys() if keys is None else keys
    return {k: fit_metric(k, pilot.values[pilot.values["key"] == k]) for k in keys}

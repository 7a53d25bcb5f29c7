"""Metric lists, allowed values, display names and significance stars shared by every
analysis module.

The study's conditions (codes, labels, colours) are data, read from the export: see
``hcsf_analysis.conditions``. So are the questionnaire metrics' labels (study.json's
``protocol.questionnaire.metrics``, read by ``hcsf_analysis.questionnaire``): `MetricLabels`
holds them, and shows a readable form of the id only for a metric the protocol gives no label.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from numbers import Integral, Real
from typing import Any

CORE_METRICS: tuple[str, ...] = ("robustness", "agency", "comfort", "satisfaction")
FILTER_METRICS: tuple[str, ...] = (
    "trustworthiness",
    "predictability",
    "interpretability",
    "competence",
)
LIKERT_METRICS: tuple[str, ...] = CORE_METRICS + FILTER_METRICS

SESSION_STATUSES: tuple[str, ...] = ("running", "completed", "aborted", "interrupted")
"""What sessions.csv's ``status`` may hold (``running``: exported mid-session); only
``completed`` sessions are analysed (``hcsf_analysis.exclusions``)."""
EVENT_KINDS: tuple[str, ...] = ("out_of_track", "collision", "reset", "lap")
POLARITIES: tuple[str, ...] = ("affirmative", "negated")


def stars(p: float | None) -> str:
    """Significance stars as in the paper: * p < .05, ** p < .01, *** p < .001."""
    if p is None or p != p:
        return ""
    if p < 0.001:
        return "***"
    if p < 0.01:
        return "**"
    if p < 0.05:
        return "*"
    return ""


MEASURE_LABELS: dict[str, str] = {
    "out_of_track_per_min": "out-of-track incidents per minute",
    "collisions_per_min_near_opponent": "collisions per minute (< 3 m)",
    "failures_per_min": "failures per minute",
    "final_lap_time": "final lap time",
    "im_mean": "average I.M.",
    "intervention_frequency": "intervention frequency",
    "id_mean": "average I.D. (all steps)",
    "id_mean_intervened": "average I.D. (intervened steps)",
    "jerk_mean": "average jerk (all steps)",
    "jerk_mean_intervened": "average jerk (intervened steps)",
    "skill": "initial skill",
    "out_of_track_per_min_count": "out-of-track incidents as counts (GEE rate ratio)",
    "collisions_per_min_near_opponent_count": "collisions (< 3 m) as counts (GEE rate ratio)",
    "failures_per_min_count": "failures as counts (GEE rate ratio)",
}
"""Readable names of the measures in the test records (``measure``, without ``_change``;
``<measure>_count``: a verdict's piece from the count model of that rate)."""


OTHER_METRIC_NAMES: dict[str, str] = {
    "performance": "Performance",
    "over_reliance": "Over-reliance",
    "skill": "Initial skill",
}
"""Names of the record metrics that are not questionnaire metrics (the protocol labels none)."""


def readable(identifier: str) -> str:
    """An id in words, for a metric the protocol gives no label: ``over_reliance`` → "Over reliance"."""
    return upper_first(identifier.replace("_", " ").strip())


def upper_first(text: str) -> str:
    """``text`` with its first letter upper-cased and the rest as written ("I.M." stays)."""
    return text[:1].upper() + text[1:]


@dataclass(frozen=True)
class MetricLabels:
    """Display names of the metrics the records and figures carry.

    ``declared`` maps a questionnaire metric's id to the protocol's label of it (study.json's
    ``protocol.questionnaire.metrics``); a metric it lacks is shown by `OTHER_METRIC_NAMES`
    or else a readable form of its id (`readable`).

    Examples
    --------
    >>> names = MetricLabels({"agency": "Sense of agency"})
    >>> names.label("agency"), names.label("comfort"), names.label("over_reliance")
    ('Sense of agency', 'Comfort', 'Over-reliance')
    >>> names.unlabelled(["agency", "comfort", "performance"])
    ['comfort']
    """

    declared: Mapping[str, str] = field(default_factory=dict)

    def label(self, metric: str) -> str:
        """The protocol's label of ``metric``, else its name in words."""
        return self.declared.get(metric) or OTHER_METRIC_NAMES.get(metric) or readable(metric)

    def unlabelled(self, metrics: Iterable[str]) -> list[str]:
        """The questionnaire metrics among ``metrics`` that the protocol gives no label, in
        `LIKERT_METRICS` order."""
        have = set(metrics)
        return [m for m in LIKERT_METRICS if m in have and not self.declared.get(m)]


def measure_label(metric: str, measure: str, names: MetricLabels | None = None) -> str:
    """A record's measure in words: ``agency`` + ``likert_change`` → "Agency score (change)"
    (the metric's label from ``names``, by default a readable form of its id)."""
    names = names or MetricLabels()
    base = measure.removesuffix("_change")
    if base == "likert":
        text = f"{names.label(metric)} score"
    else:
        text = MEASURE_LABELS.get(base, base.replace("_", " "))
    return f"{text} (change)" if measure.endswith("_change") else text


def whole_df(df: Any) -> Any:
    """A degree of freedom as an int where it is a whole number (80.0 → 80), so tables and
    CSVs print "F(2, 80)" and not "F(2.0, 80.0)"; a fractional one (Welch's 57.3) and a
    missing one (None, NaN → None) are kept as they are."""
    if df is None or (isinstance(df, Real) and not math.isfinite(df)):
        return None
    if isinstance(df, Integral) or float(df).is_integer():
        return int(df)
    return float(df)


def format_df(df: Any) -> str:
    """A degree of freedom as the tables print it: "80", or "57.3" for a fractional one."""
    value = whole_df(df)
    if value is None:
        return "n/a"
    return str(value) if isinstance(value, int) else f"{value:.1f}"


def format_p(p: float | None) -> str:
    """A p-value as papers print it: "p < .001", else three decimals without the zero."""
    if p is None or p != p:
        return "p = n/a"
    if p < 0.001:
        return "p < .001"
    return "p = " + f"{p:.3f}".removeprefix("0")

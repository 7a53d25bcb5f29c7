"""The protocol's metric table (study.json's ``protocol.analysis``): for each metric the
unit of its equivalence margin, the margin itself, and the filter kinds of the conditions
it exists under.

The margin is the largest difference between two groups that still counts as "no worse"
(TOST, `hcsf_analysis.stats.tost`, at ``equivalence_alpha`` on each side); ``filters``
says which conditions a measure compares: a measure of interventions (I.M., intervention
frequency, I.D. and jerk on intervened steps) is zero or missing by construction without a
filter, so it compares the filter conditions only. The platform validates the table when
it loads the protocol (docs/protocol-format.md, "[analysis]"); an export made before the
protocol had the section is analysed with `DEFAULTS`, the same documented defaults, and a
note saying so.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from hcsf_analysis.conditions import FILTER_KINDS, Conditions
from hcsf_analysis.export_folder import ExportError

__all__ = [
    "DEFAULTS",
    "LIKERT_MARGIN",
    "LIKERT_UNIT",
    "NO_SECTION",
    "MetricRule",
    "MetricTable",
    "default_section",
    "metric_table",
    "table_key",
]

LIKERT_UNIT = "points"
LIKERT_MARGIN = 0.5
"""A questionnaire metric's default margin: half a Likert point."""

_FILTERED = ("hcsf", "lrsf")


@dataclass(frozen=True)
class MetricRule:
    """One row of the metric table."""

    unit: str
    margin: float
    filters: tuple[str, ...] = FILTER_KINDS


DEFAULTS: dict[str, MetricRule] = {
    "failures_per_min": MetricRule("1/min", 0.1),
    "out_of_track_per_min": MetricRule("1/min", 0.1),
    "collisions_per_min_near_opponent": MetricRule("1/min", 0.5),
    "final_lap_time": MetricRule("s", 2.0),
    "im_mean": MetricRule("action", 0.05, _FILTERED),
    "intervention_frequency": MetricRule("fraction", 0.05, _FILTERED),
    "id_mean": MetricRule("action^2", 0.001),
    "id_mean_intervened": MetricRule("action^2", 0.005, _FILTERED),
    "jerk_mean": MetricRule("m/s^3", 0.5),
    "jerk_mean_intervened": MetricRule("m/s^3", 0.5, _FILTERED),
}
"""The trajectory metrics' documented defaults (the platform's ``TRAJECTORY_METRICS``)."""

NO_SECTION = (
    "study.json's protocol has no analysis section (an export made before the protocol "
    "stated equivalence margins): the documented default margins and metric table were used "
    "(docs/analysis.md, 'Equivalence margins')."
)


def table_key(metric: str, measure: str) -> str:
    """The metric table's row of a record: the questionnaire metric for a Likert score,
    else the trajectory measure (``failures_per_min_change`` and the count model's
    ``failures_per_min_count`` → ``failures_per_min``)."""
    base = measure.removesuffix("_change").removesuffix("_count")
    return metric if base == "likert" else base


@dataclass(frozen=True)
class MetricTable:
    """The metric table in use and whether study.json stated it (``declared``)."""

    rules: Mapping[str, MetricRule] = field(default_factory=lambda: dict(DEFAULTS))
    equivalence_alpha: float = 0.05
    declared: bool = False

    def rule(self, key: str) -> MetricRule:
        """The row of ``key``; a metric the table leaves out gets its documented default (a
        trajectory metric its own unit and margin, a questionnaire metric the Likert one)."""
        return self.rules.get(key) or DEFAULTS.get(key) or MetricRule(LIKERT_UNIT, LIKERT_MARGIN)

    def scope(self, conditions: Conditions, keys: Iterable[str]) -> dict[str, tuple[str, ...]]:
        """Row → the condition codes it compares (those whose filter kind it lists); rows
        that apply to every condition, or a study without declared kinds, are left out."""
        if not conditions.declared:
            return {}
        out = {}
        for key in keys:
            kinds = self.rule(key).filters
            if set(FILTER_KINDS) <= set(kinds):
                continue
            out[key] = tuple(c.code for c in conditions.items if c.kind in kinds)
        return out


def default_section(likert_metrics: Iterable[str]) -> dict[str, Any]:
    """The defaults as study.json's ``protocol.analysis`` states them (the platform's
    packaged protocol writes the same), for the given questionnaire metrics."""
    rows: dict[str, Any] = {m: {"unit": LIKERT_UNIT, "margin": LIKERT_MARGIN,
                                "filters": list(FILTER_KINDS)} for m in likert_metrics}  # fmt: skip
    for key, r in DEFAULTS.items():
        rows[key] = {"unit": r.unit, "margin": r.margin, "filters": list(r.filters)}
    return {"equivalence_alpha": 0.05, "metrics": rows}


def _fail(where: str, problem: str) -> ExportError:
    return ExportError(f"study.json: protocol.analysis{where}: {problem}")


def _rule(metric: str, row: Any) -> MetricRule:
    where = f".metrics.{metric}"
    if not isinstance(row, dict):
        raise _fail(where, "must be a table with unit, margin and filters")
    margin, unit = row.get("margin"), row.get("unit")
    if not isinstance(margin, int | float) or isinstance(margin, bool):
        raise _fail(where, "margin missing or not a number")
    if not margin > 0:
        raise _fail(where, f"margin must be greater than 0, got {margin:g}")
    if not math.isfinite(margin):  # an infinite margin would call anything equivalent
        raise _fail(where, f"margin must be finite, got {margin:g}")
    expected = DEFAULTS[metric].unit if metric in DEFAULTS else LIKERT_UNIT
    if unit != expected:
        raise _fail(where, f"margin given in {unit!r}, but {metric} is in {expected!r}")
    filters = row.get("filters", list(FILTER_KINDS))
    if not isinstance(filters, list) or not filters or not set(filters) <= set(FILTER_KINDS):
        raise _fail(where, f"filters must be a non-empty list of {', '.join(FILTER_KINDS)}")
    return MetricRule(unit, float(margin), tuple(filters))


def metric_table(study: Mapping[str, Any]) -> MetricTable:
    """The metric table study.json states (``protocol.analysis``), else the defaults.

    Raises
    ------
    ExportError
        The section is malformed: one line naming the metric and the problem (the platform
        refuses the same at protocol load, so only a hand-edited export gets here).
    """
    protocol = study.get("protocol")
    section = protocol.get("analysis") if isinstance(protocol, dict) else None
    if section is None:
        return MetricTable()
    if not isinstance(section, dict) or not isinstance(section.get("metrics"), dict):
        raise _fail("", "must hold a metrics table")
    alpha = section.get("equivalence_alpha", 0.05)
    if not isinstance(alpha, int | float) or not 0 < alpha < 0.5:
        raise _fail(".equivalence_alpha", f"must lie in (0, 0.5), got {alpha!r}")
    rules = {metric: _rule(metric, row) for metric, row in section["metrics"].items()}
    return MetricTable(rules=rules, equivalence_alpha=float(alpha), declared=True)

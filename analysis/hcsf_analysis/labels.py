"""Metric lists, allowed values and significance stars shared by every analysis module.

The study's conditions (codes, labels, colours) are data, read from the export: see
``hcsf_analysis.conditions``.
"""

from __future__ import annotations

CORE_METRICS: tuple[str, ...] = ("robustness", "agency", "comfort", "satisfaction")
FILTER_METRICS: tuple[str, ...] = (
    "trustworthiness",
    "predictability",
    "interpretability",
    "competence",
)
LIKERT_METRICS: tuple[str, ...] = CORE_METRICS + FILTER_METRICS

SESSION_STATUSES: tuple[str, ...] = ("completed", "aborted", "interrupted")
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
    "collisions_per_min_3m": "collisions per minute (< 3 m)",
    "failures_per_min": "failures per minute",
    "final_lap_time": "final lap time",
    "im_mean": "average I.M.",
    "intervention_frequency": "intervention frequency",
    "id_mean": "average I.D. (all steps)",
    "id_mean_intervened": "average I.D. (intervened steps)",
    "jerk_mean": "average jerk (all steps)",
    "jerk_mean_intervened": "average jerk (intervened steps)",
    "skill": "initial skill",
}
"""Readable names of the measures in the test records (``measure``, without ``_change``)."""


def measure_label(metric: str, measure: str) -> str:
    """A record's measure in words: ``agency`` + ``likert_change`` → "agency score (change)"."""
    base = measure.removesuffix("_change")
    text = f"{metric} score" if base == "likert" else MEASURE_LABELS.get(base, base)
    return f"{text} (change)" if measure.endswith("_change") else text


def format_p(p: float | None) -> str:
    """A p-value as papers print it: "p < .001", else three decimals without the zero."""
    if p is None or p != p:
        return "p = n/a"
    if p < 0.001:
        return "p < .001"
    return "p = " + f"{p:.3f}".removeprefix("0")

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

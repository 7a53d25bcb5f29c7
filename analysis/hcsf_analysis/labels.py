"""Codes, display labels and metric lists shared by every analysis module.

Condition codes are never the string ``None``: pandas reads it as missing and the
whole unassisted group would silently vanish from an ANOVA.
"""

from __future__ import annotations

GROUPS: tuple[str, ...] = ("hcsf", "lrsf", "unassisted")
GROUP_LABELS: dict[str, str] = {"hcsf": "HCSF", "lrsf": "LRSF", "unassisted": "None"}
GROUP_COLORS: dict[str, str] = {"hcsf": "#1f77b4", "lrsf": "#d62728", "unassisted": "#7f7f7f"}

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


def group_label(code: str) -> str:
    """Display label for a condition code (``unassisted`` shows as "None")."""
    return GROUP_LABELS.get(code, code)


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

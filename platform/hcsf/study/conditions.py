"""From a protocol condition to the safety filter that runs it (the protocol's names → the filter's).

A condition's code and label are data (study_protocol/); its ``filter`` key names the filter
kind (``hcsf``, ``lrsf``, ``none``: ``hcsf.safety.filters.KINDS``) and its other keys the
filter's parameters.
"""

from __future__ import annotations

from hcsf.protocol import Condition
from hcsf.safety.filters import SafetyFilter, make_filter
from hcsf.safety.monitor import SafetyMonitor


def filter_params(condition: Condition) -> dict[str, object]:
    """The design parameters a protocol condition sets, under the filter's names."""
    params: dict[str, object] = {}
    if condition.gamma is not None:
        params["gamma"] = condition.gamma
    if condition.candidates is not None:
        params["n_candidates"] = condition.candidates
    if condition.threshold is not None:
        params["threshold"] = condition.threshold
    return params


def filter_for(condition: Condition, monitor: SafetyMonitor | None) -> SafetyFilter:
    """The filter of `condition`: its kind, with its parameters from the protocol."""
    return make_filter(condition.filter, monitor, filter_params(condition))

"""Simulation-based power from a pilot (`hcsf power`, docs/power.md).

`pilot.py` reads a pilot export into the values each claim's metrics take and fits, per
metric, the group × session means and the variance components by a mixed model;
`design.py` holds the study sizes, the assumed effects (``--effect``) and the checks of
the inputs; `simulate.py` draws one study of a size from the fit and runs on it the
analysis of `hcsf analyze` (procedure → evidence → verdicts; `fast.py` runs the
procedure on the study's arrays, `tukey.py` its Tukey p-values vectorised); `summary.py` turns the
studies' verdicts into power.csv, power.json, the figure and the preregistration text.
"""

from hcsf_analysis.power.design import Effect, PowerInputError, group_sizes, parse_effects
from hcsf_analysis.power.pilot import MetricFit, Pilot, fit_pilot, read_pilot
from hcsf_analysis.power.simulate import PowerSpec, StudyOutcome, run_study, study_tasks
from hcsf_analysis.power.summary import power_table, wilson, write_outputs

__all__ = [
    "Effect",
    "MetricFit",
    "Pilot",
    "PowerInputError",
    "PowerSpec",
    "StudyOutcome",
    "fit_pilot",
    "group_sizes",
    "parse_effects",
    "power_table",
    "read_pilot",
    "run_study",
    "study_tasks",
    "wilson",
    "write_outputs",
]

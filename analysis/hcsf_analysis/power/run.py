"""`hcsf power` in two steps around the mapping of its studies: `prepare` (read and check
every input, fit the pilot, list the seeded studies) and `finish` (power.csv, power.json,
the figure and the preregistration paragraph). The command line maps `run_study` over
the plan's tasks in between (on local processes or a Ray cluster: `hcsf.tasks`)."""

from __future__ import annotations

import importlib.metadata
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from hcsf_analysis.load import load_export
from hcsf_analysis.power.design import (
    EFFECT_MEANING,
    Effect,
    PowerInputError,
    check_sizes,
    group_sizes,
    parse_effects,
    parse_sizes,
)
from hcsf_analysis.power.pilot import (
    CLAIM_KEYS,
    MetricFit,
    Pilot,
    check_pilot,
    fit_pilot,
    read_pilot,
)
from hcsf_analysis.power.simulate import PowerSpec, StudyOutcome, StudyTask, study_tasks
from hcsf_analysis.power.summary import (
    MC_CONFIDENCE,
    TARGET,
    needed_sizes,
    power_table,
    significance_rates,
    write_outputs,
)

__all__ = ["PowerPlan", "PowerResult", "finish", "prepare"]

_VERSIONS = ("numpy", "scipy", "pandas", "statsmodels", "plotly")


@dataclass(frozen=True)
class PowerPlan:
    """A checked run: the pilot, its fit, the assumed effects and the studies to run."""

    export: Path
    pilot: Pilot
    fits: Mapping[str, MetricFit]
    effects: tuple[Effect, ...]
    sizes: tuple[int, ...]
    studies: int
    seed: int
    spec: PowerSpec
    tasks: list[StudyTask] = field(repr=False)


@dataclass(frozen=True)
class PowerResult:
    """What `finish` wrote: the table, the smallest N reaching 80% per claim, the files."""

    table: pd.DataFrame
    needed: dict[str, int | None]
    files: list[str]
    notes: list[str]


def prepare(
    export: Path, participants: str, studies: int, seed: int, effects: Sequence[str]
) -> PowerPlan:
    """Every input checked (one line naming the first problem) before any study runs."""
    if studies < 1:
        raise PowerInputError(f"--studies must be at least 1, got {studies}")
    sizes = parse_sizes(participants)
    assumed = parse_effects(effects, CLAIM_KEYS)
    pilot = read_pilot(load_export(export))
    check_pilot(pilot, f"{export}")
    check_sizes(sizes, pilot.conditions)
    fits = fit_pilot(pilot, list(CLAIM_KEYS))
    spec = PowerSpec(fits, pilot.conditions, pilot.table, pilot.names).with_effects(assumed)
    tasks = study_tasks(spec, sizes, studies, seed)
    return PowerPlan(export, pilot, fits, assumed, sizes, studies, seed, spec, tasks)


def _versions(software: Mapping[str, str]) -> dict[str, str]:
    out = dict(software)
    for name in _VERSIONS:
        out[name] = importlib.metadata.version(name)
    return out


def _record(
    plan: PowerPlan, outcomes: Sequence[StudyOutcome], software: Mapping[str, str]
) -> dict[str, Any]:
    """power.json: the inputs, the seeding, the fitted components and the versions."""
    pilot = plan.pilot
    return {
        "inputs": {
            "pilot": str(plan.export),
            "pilot_participants": sum(pilot.group_sizes.values()),
            "pilot_groups": pilot.group_sizes,
            "participants": list(plan.sizes),
            "group_sizes": {str(n): group_sizes(n, pilot.conditions) for n in plan.sizes},
            "studies": plan.studies,
            "seed": plan.seed,
            "effects": {e.key: e.delta for e in plan.effects},
            "effect_meaning": EFFECT_MEANING,
        },
        "seeds": {
            "seed": plan.seed,
            "scheme": "numpy SeedSequence(seed).spawn(sizes × studies); study k of size j "
            "(in --participants order, ascending) draws from child j·studies + k, whatever "
            "runs it",
        },
        "procedure": asdict(plan.spec.procedure),
        "monte_carlo_confidence": MC_CONFIDENCE,
        "target_power": TARGET,
        "fits": {k: f.as_json() for k, f in plan.fits.items()},
        "simulated_means": {
            k: [{"group": g, "session": s, "mean": m} for (g, s), m in f.means.items()]
            for k, f in plan.spec.fits.items()
        },
        "omnibus_significance": significance_rates(outcomes, plan.sizes),
        "versions": _versions(software),
    }


def finish(
    plan: PowerPlan,
    outcomes: Sequence[StudyOutcome],
    out: Path,
    static: bool = True,
    software: Mapping[str, str] | None = None,
) -> PowerResult:
    """Write the run's files into ``out`` from its studies' outcomes (in task order)."""
    table = power_table(outcomes, plan.sizes)
    record = _record(plan, outcomes, software or {})
    files, notes = write_outputs(out, table, record, static)
    return PowerResult(table, needed_sizes(table), files, notes)

"""The simulated filter study (``hcsf evaluate-filters``): every condition of the protocol against
synthetic drivers of each skill, or the paper's γ ablation.

The per-step measures are handed in (``measures``): the paper's definitions live in the
analysis package, which only the composition root may import. The tables come back for the
caller to render (hcsf_analysis.filter_report).

Example::

    run = evaluate_filters(protocol, measures=step_measures, minutes=1.0, skills=[1, 3],
                           drivers=2, seed=0)
    run.table        # one row per condition and skill: the trajectory metrics
    run.meta         # what the pages print about the run: track, minutes, seed, ...
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hcsf.protocol import Protocol


@dataclass
class FilterEvaluation:
    """What one evaluation made: the condition → filter kinds, the pages' metadata, and either
    the condition table with its warning windows or the γ sweep."""

    kinds: dict[str, str]
    meta: dict[str, str]
    table: Any = None
    warnings: Any = None
    sweep: Any = None


def evaluate_filters(
    protocol: Protocol,
    *,
    measures: Callable[..., Any],
    minutes: float,
    skills: list[int],
    drivers: int,
    seed: int,
    monitor: Path | None = None,
    gamma_sweep: bool = False,
    sweep_skill: int | None = None,
    progress: Callable[[str], None] | None = None,
    novices: str = "synthetic",
    driver_mix: Path | None = None,
) -> FilterEvaluation:
    """Drive every condition (or, with ``gamma_sweep``, HCSF at each γ: the overtaking policy,
    or ``drivers`` synthetic drivers of ``sweep_skill``) on the default circuit. ``novices``:
    the synthetic drivers' family (``synthetic`` or ``people``, the latter by the mix file
    ``driver_mix``, default the packaged one; hcsf.sim.people)."""
    from hcsf.safety.loading import load_monitor, packaged_monitor
    from hcsf.safety.shaping import monitor_shaping
    from hcsf.sim.people import load_driver_mix
    from hcsf.sim.track_io import default_circuit
    from hcsf.study import filter_eval

    kinds = {c.code: c.filter for c in protocol.conditions}
    mixes = load_driver_mix(driver_mix) if novices == "people" else None
    track = default_circuit()
    safety = load_monitor(monitor if monitor is not None else packaged_monitor(), track)
    meta = {"track": track.name, "minutes per driver": f"{minutes:g}", "seed": str(seed)}
    if novices != "synthetic":
        meta["novices"] = novices + (f" ({driver_mix})" if driver_mix is not None else "")
    if gamma_sweep:
        sweep = filter_eval.gamma_sweep(
            track, filter_eval.protocol_hcsf_at(protocol, safety), measures=measures,
            minutes=minutes, seed=seed, skill=sweep_skill, drivers=drivers, novices=novices,
            mixes=mixes,
        )  # fmt: skip
        return FilterEvaluation(kinds=kinds, meta=meta, sweep=sweep)
    run = filter_eval.simulate_filters(
        track, filter_eval.protocol_filters(protocol, safety), measures=measures, skills=skills,
        minutes=minutes, drivers=drivers, seed=seed, progress=progress, novices=novices,
        mixes=mixes,
    )  # fmt: skip
    meta.update({"skills": ",".join(map(str, skills)), "drivers per cell": str(drivers)})
    meta["monitor's V"] = monitor_shaping(safety.info.training).unit
    return FilterEvaluation(kinds=kinds, meta=meta, table=run.table, warnings=run.warnings)

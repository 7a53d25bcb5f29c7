"""`hcsf evaluate-filters --seeds A-B`: one filter evaluation per seed, run as tasks on local
processes or a Ray cluster (`hcsf.tasks.map_tasks`), stacked into one table with a ``seed``
column (docs/cluster.md)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from hcsf.errors import HcsfError
from hcsf.services.filters import FilterEvaluation


@dataclass(frozen=True)
class SeedJob:
    """One seed's evaluation: plain, picklable values (a Ray task's argument)."""

    seed: int
    protocol_dir: str | None
    minutes: float
    skills: tuple[int, ...]
    drivers: int
    monitor: str | None = None
    gamma_sweep: bool = False
    sweep_skill: int | None = None
    novices: str = "synthetic"
    driver_mix: str | None = None


def parse_seeds(text: str) -> list[int]:
    """``A-B`` (inclusive, A ≤ B) or a single ``A`` → the seeds; anything else is refused."""
    first, sep, last = text.strip().partition("-")
    try:
        a, b = int(first), int(last if sep else first)
    except ValueError:
        raise HcsfError(f"--seeds must be A-B with whole numbers A ≤ B, got {text!r}") from None
    if a < 0 or b < a:
        raise HcsfError(f"--seeds must be A-B with 0 ≤ A ≤ B, got {text!r}")
    return list(range(a, b + 1))


def evaluate_seed(job: SeedJob) -> FilterEvaluation:
    """`evaluate_filters` for one seed, on one core (a task's function: importable by name)."""
    import torch

    from hcsf.protocol import load_protocol
    from hcsf.services.filters import evaluate_filters
    from hcsf_analysis.metrics import step_measures

    torch.set_num_threads(1)
    return evaluate_filters(
        load_protocol(job.protocol_dir), measures=step_measures, minutes=job.minutes,
        skills=list(job.skills), drivers=job.drivers, seed=job.seed,
        monitor=Path(job.monitor) if job.monitor else None, gamma_sweep=job.gamma_sweep,
        sweep_skill=job.sweep_skill, novices=job.novices,
        driver_mix=Path(job.driver_mix) if job.driver_mix else None,
    )  # fmt: skip


def run_seeds(jobs: list[SeedJob], ray: str | None) -> list[FilterEvaluation]:
    """Every job as a task: on the Ray cluster at ``ray`` (or RAY_ADDRESS), else locally."""
    from hcsf.tasks import map_tasks, ray_address_of

    return map_tasks(evaluate_seed, jobs, ray_address=ray_address_of(ray))


def stacked(runs: list[FilterEvaluation], seeds: list[int], part: str) -> pd.DataFrame:
    """One table of every seed's ``part`` (table, warnings or sweep), ``seed`` first."""
    frames = [getattr(r, part).assign(seed=s) for r, s in zip(runs, seeds, strict=True)]
    table = pd.concat(frames, ignore_index=True)
    return table[["seed", *[c for c in table.columns if c != "seed"]]]


def write_seeds(out: Path, runs: list[FilterEvaluation], seeds: list[int]) -> list[Path]:
    """``seed-N/`` (the files of a one-seed run) per seed and the stacked ``*_by_seed.csv``."""
    from hcsf.files import write_atomic
    from hcsf_analysis import filter_report

    written = []
    for run, seed in zip(runs, seeds, strict=True):
        folder = out / f"seed-{seed}"
        folder.mkdir(parents=True, exist_ok=True)
        files = filter_report.outputs(run.table, run.sweep, run.meta, kinds=run.kinds,
                                      warnings=run.warnings)  # fmt: skip
        written += [write_atomic(folder / name, text) for name, text in files.items()]
    parts = ("sweep",) if runs[0].sweep is not None else ("table", "warnings")
    names = {"table": "filters_by_seed.csv", "warnings": "warnings_by_seed.csv",
             "sweep": "gamma_sweep_by_seed.csv"}  # fmt: skip
    for part in parts:
        text = stacked(runs, seeds, part).to_csv(index=False)
        written.append(write_atomic(out / names[part], text))
    return written

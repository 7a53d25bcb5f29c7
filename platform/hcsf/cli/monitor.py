"""The safety monitor's commands (`hcsf train`, `export-monitor`, `evaluate-monitor`) and the
simulated filter study (`hcsf evaluate-filters`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

from hcsf.cli.options import app_context, levels_text, skill_levels, synthetic_level
from hcsf.errors import HcsfError

if TYPE_CHECKING:
    from hcsf.safety.monitor import SafetyMonitor
    from hcsf.sim.track import Track


def train_command(
    config: Path = typer.Option(
        None, "--config", help="Training config (TOML); default: the shipped default config."
    ),
    out: Path = typer.Option(Path("hcsf-train"), "--out", help="Folder for the run's files."),
    resume: bool = typer.Option(
        False, "--resume", help="Continue from the newest good checkpoint in --out."
    ),
    track: Path = typer.Option(
        None, "--track", help="Train on this track file (TUMFTM or assetto_corsa_gym CSV)."
    ),
) -> None:
    """Train the safety monitor (SAC on the discounted safety Bellman equation)."""
    from dataclasses import replace

    from hcsf.safety.training.config import load_config, packaged_config
    from hcsf.safety.training.sac import train

    cfg = load_config(config if config is not None else packaged_config("default"))
    if track is not None:
        cfg = replace(cfg, track=str(track))
    train(cfg, out, resume=resume, echo=typer.echo)


def export_monitor_command(
    checkpoints: list[Path] = typer.Argument(
        ...,
        help="A checkpoint's ckpt-*.json, or a run folder (its newest good checkpoint); "
        "several of one run: their weights averaged.",
    ),
    out: Path = typer.Option(..., "--out", help="The monitor file to write (must not exist)."),
) -> None:
    """Write the monitor of a training checkpoint (or the weight average of several)."""
    from hcsf.safety.training.sac import export_monitor

    path = export_monitor(checkpoints, out)
    typer.echo(f"wrote {path}")


def evaluate_monitor_command(
    monitor: Path = typer.Option(
        None, "--monitor", help="Monitor file; default: the monitor shipped with the package."
    ),
    out: Path = typer.Option(None, "--out", help="Folder for monitor.json and monitor.html."),
    states: int = typer.Option(1000, "--states", help="Dangerous start states to draw."),
    horizon: float = typer.Option(5.0, "--horizon", help="Seconds the fallback must survive."),
    cars: int = typer.Option(100, "--cars", help="Cars simulated at once."),
    seed: int = typer.Option(12345, "--seed", help="Seed of the start-state draw."),
    draw_with: Path = typer.Option(
        None,
        "--draw-with",
        help="Monitor whose Q draws the start states (default: the evaluated one); "
        "monitors evaluated with the same one and seed share their start states.",
    ),
) -> None:
    """Fallback failure rate and V's sign calibration from dangerous start states.

    With --out: monitor.json, monitor.html and model-card.md (the monitor's card).
    """
    from hcsf.safety.loading import packaged_monitor
    from hcsf.safety.training.evaluate import evaluate, format_table, write_outputs
    from hcsf.safety.training.model_card import render_model_card
    from hcsf.sim.track_io import default_circuit

    path = monitor if monitor is not None else packaged_monitor()
    loaded = monitor_for(path)
    result = evaluate(
        loaded, default_circuit(), states=states, horizon_s=horizon, cars=cars, seed=seed,
        draw_with=draw_with,
    )  # fmt: skip
    typer.echo(format_table(result))
    if out is not None:
        written = [*write_outputs(result, out), out / "model-card.md"]
        written[-1].write_text(render_model_card(loaded, path, result), encoding="utf-8")
        for file in written:
            typer.echo(f"wrote {file}")


def monitor_for(path: Path | None, track: Track | None = None) -> SafetyMonitor:
    """A monitor file checked against this simulator and ``track`` (default: the default
    circuit; file default: the shipped monitor); an unreadable or mismatched file is one
    clear error."""
    from hcsf.safety.loading import load_monitor, packaged_monitor
    from hcsf.sim.track_io import default_circuit

    return load_monitor(
        path if path is not None else packaged_monitor(), track or default_circuit()
    )


def _skills(text: str, scale: list[int]) -> list[int]:
    """``"1,3"`` → [1, 3]; each a level of the protocol's skill scale."""
    try:
        skills = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise HcsfError(f"--skills must be comma-separated integers, got {text!r}") from None
    bad = [k for k in skills if k not in scale]
    if not skills or bad:
        raise HcsfError(f"--skills must name levels {levels_text(scale)}, got {text!r}")
    return skills


def _sweep_skill(driver: str, scale: list[int]) -> int | None:
    """``overtaking`` → None (the paper's sweep driver); ``synthetic:2`` → 2."""
    if driver == "overtaking":
        return None
    level = synthetic_level(driver, scale)
    if level is None:
        raise HcsfError(
            "--sweep-driver must be overtaking or synthetic:SKILL with SKILL "
            f"{levels_text(scale)}, got {driver!r}"
        )
    return level


def _check_novices(novices: str, driver_mix: Path | None) -> None:
    """A known novice family, and for ``people`` a usable mix file: else one line (exit 2)."""
    from hcsf.sim.people import NOVICE_FAMILIES, DriverMixError, load_driver_mix

    if novices not in NOVICE_FAMILIES:
        raise HcsfError(f"--novices must be one of {', '.join(NOVICE_FAMILIES)}, got {novices!r}")
    if driver_mix is not None and novices != "people":
        raise HcsfError("--driver-mix applies only with --novices people")
    if novices == "people":
        try:
            load_driver_mix(driver_mix)
        except DriverMixError as exc:
            raise HcsfError(f"--driver-mix: {exc}") from None


def evaluate_filters_command(
    ctx: typer.Context,
    out: Path = typer.Option(None, "--out", help="Folder for filters.csv, gamma_sweep.csv, pages."),
    minutes: float = typer.Option(
        None, "--minutes", help="Minutes per driver; default: the protocol's session 2."
    ),
    skills: str = typer.Option("1,2,3,4,5", "--skills", help="Skill levels, e.g. 1,3."),
    drivers: int = typer.Option(2, "--drivers", help="Synthetic drivers per condition and skill."),
    seed: int = typer.Option(0, "--seed", help="Seed of drivers and opponents."),
    gamma_sweep: bool = typer.Option(
        False, "--gamma-sweep", help="Run the paper's γ ablation instead (overtaking policy)."
    ),
    sweep_driver: str = typer.Option(
        "overtaking",
        "--sweep-driver",
        help="Who drives the γ sweep: overtaking (the paper's) or synthetic:SKILL "
        "(--drivers people of that skill, each at every γ).",
    ),
    monitor: Path = typer.Option(
        None, "--monitor", help="Monitor file; default: the monitor shipped with the package."
    ),
    novices: str = typer.Option(
        "synthetic",
        "--novices",
        help="Synthetic drivers' family: synthetic (last-second slips) or people (errors "
        "that build over seconds, by --driver-mix).",
    ),
    driver_mix: Path = typer.Option(
        None, "--driver-mix", help="The people family's mix per skill (TOML); default: packaged."
    ),
    seeds: str = typer.Option(
        None, "--seeds", help="A-B: one evaluation per seed (instead of --seed), run as tasks."
    ),
    ray: str = typer.Option(
        None,
        "--ray",
        help="With --seeds: run them on the Ray cluster at this address "
        "(default: RAY_ADDRESS; none: local processes).",
    ),
) -> None:
    """Every condition against synthetic drivers of each skill (the paper's trajectory metrics)."""
    from hcsf.services.filters import evaluate_filters
    from hcsf.study.filter_eval import assisted_minutes
    from hcsf_analysis import filter_report
    from hcsf_analysis.metrics import step_measures

    protocol = app_context(ctx).protocol
    minutes = assisted_minutes(protocol) if minutes is None else minutes
    if not minutes > 0:
        raise HcsfError(f"--minutes must be > 0, got {minutes}")
    if drivers < 1:
        raise HcsfError(f"--drivers must be >= 1, got {drivers}")
    scale = skill_levels(protocol)
    levels = _skills(skills, scale)
    sweep_skill = _sweep_skill(sweep_driver, scale)
    if sweep_driver != "overtaking" and not gamma_sweep:
        raise HcsfError("--sweep-driver applies only with --gamma-sweep")
    _check_novices(novices, driver_mix)
    if seeds is not None:
        return _by_seed(ctx, seeds, ray, out, minutes, levels, drivers, monitor, gamma_sweep,
                        sweep_skill, novices, driver_mix)  # fmt: skip
    if ray is not None:
        raise HcsfError("--ray applies only with --seeds A-B")
    run = evaluate_filters(
        protocol, measures=step_measures, minutes=minutes, skills=levels, drivers=drivers,
        seed=seed, monitor=monitor, gamma_sweep=gamma_sweep, sweep_skill=sweep_skill,
        progress=lambda line: typer.echo(line, err=True), novices=novices, driver_mix=driver_mix,
    )  # fmt: skip
    if gamma_sweep:
        run.meta["sweep driver"] = sweep_driver + (
            f", {drivers} drivers per γ" if sweep_skill is not None else ""
        )
        typer.echo(f"sweep driver: {run.meta['sweep driver']}")
        typer.echo(filter_report.format_table(run.sweep))
        typer.echo(filter_report.format_checks(filter_report.sweep_against_paper(run.sweep)))
    else:
        typer.echo(filter_report.format_table(run.table))
        checks = filter_report.hcsf_against_paper(run.table, run.kinds)
        typer.echo(filter_report.format_checks(checks))
        typer.echo("\nwarning windows (the monitor watching the unassisted drives):")
        typer.echo(filter_report.format_warnings(run.warnings))
    if out is not None:
        from hcsf.files import write_atomic

        out.mkdir(parents=True, exist_ok=True)
        files = filter_report.outputs(run.table, run.sweep, run.meta, kinds=run.kinds,
                                      warnings=run.warnings)  # fmt: skip
        for name, text in files.items():
            typer.echo(f"wrote {write_atomic(out / name, text)}")


def _by_seed(
    ctx: typer.Context, seeds: str, ray: str | None, out: Path | None, minutes: float,
    levels: list[int], drivers: int, monitor: Path | None, gamma_sweep: bool,
    sweep_skill: int | None, novices: str, driver_mix: Path | None,
) -> None:  # fmt: skip
    """`evaluate-filters --seeds A-B`: one evaluation per seed as tasks, stacked by seed."""
    from hcsf.cli.filter_seeds import SeedJob, parse_seeds, run_seeds, stacked, write_seeds
    from hcsf_analysis import filter_report

    numbers = parse_seeds(seeds)
    folder = app_context(ctx).settings.protocol_dir
    jobs = [SeedJob(s, str(folder.resolve()) if folder else None, minutes, tuple(levels),
                    drivers, str(monitor.resolve()) if monitor else None, gamma_sweep,
                    sweep_skill, novices, str(driver_mix.resolve()) if driver_mix else None)
            for s in numbers]  # fmt: skip
    runs = run_seeds(jobs, ray)
    table = stacked(runs, numbers, "sweep" if gamma_sweep else "table")
    typer.echo(filter_report.format_table(table))
    if out is not None:
        for path in write_seeds(out, runs, numbers):
            typer.echo(f"wrote {path}")


COMMANDS = (
    ("train", train_command),
    ("export-monitor", export_monitor_command),
    ("evaluate-monitor", evaluate_monitor_command),
    ("evaluate-filters", evaluate_filters_command),
)

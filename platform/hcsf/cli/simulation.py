"""`hcsf demo` (register, assign, balance and export a demo study) and `hcsf simulate-study`
(the whole protocol for synthetic participants: docs/simulate.md)."""

from __future__ import annotations

import os
from pathlib import Path

import typer

from hcsf.cli.options import app_context
from hcsf.errors import HcsfError


def demo_command(
    ctx: typer.Context,
    participants: int = typer.Option(83, help="How many participants to register."),
    seed: int = typer.Option(0, help="Seed of the simulated skill levels."),
) -> None:
    """Run a demo study on a fresh database of its own: register, assign, balance, export."""
    from datetime import UTC, datetime

    from hcsf.store.db import make_engine
    from hcsf.study.balance import balance_labels, format_balance
    from hcsf.study.demo import run_demo

    c = app_context(ctx)
    folder = c.settings.data_dir / "demo" / datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    engine = make_engine(f"sqlite:///{folder / 'study.sqlite'}")
    result = run_demo(engine, c.protocol, folder / "export", n=participants, seed=seed)
    typer.echo(f"demo study database: {folder / 'study.sqlite'}")
    typer.echo(format_balance(result.balance, balance_labels(c.protocol)))
    typer.echo(f"export: {result.export.path} ({result.export.participants} participants)")
    typer.echo(
        f"inspect it with: HCSF_DATABASE_URL=sqlite:///{folder / 'study.sqlite'} hcsf participant list"
    )


def simulate_study_command(
    ctx: typer.Context,
    participants: int = typer.Option(
        ..., "--participants", help="How many synthetic participants."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of everything drawn (same seed, same study)."),
    minutes_scale: float = typer.Option(
        1.0, "--minutes-scale", help="Session lengths × this (0.1: 30 s, 60 s, 30 s)."
    ),
    workers: int = typer.Option(
        None, "--workers", help="Worker processes (default: one per core)."
    ),
    model: Path = typer.Option(
        None, "--model", help="Response model (TOML); default: the shipped one (docs/simulate.md)."
    ),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
    replications: int = typer.Option(
        None, "--replications", help="R independent studies, each its own database in --out."
    ),
    out: Path = typer.Option(
        None,
        "--out",
        help="With --replications: a new folder for rep-001/, … and replications.csv.",
    ),
    ray: str = typer.Option(
        None,
        "--ray",
        help="With --replications: run them on the Ray cluster at this address "
        "(default: RAY_ADDRESS; none: local processes).",
    ),
) -> None:
    """Run the whole protocol for N synthetic participants into a new study database.

    Registration and assignment, every session through the session runner on the virtual
    clock, and the questionnaire answers of the response model after each (docs/simulate.md).
    The database must be named (--db or HCSF_DATABASE_URL) and hold no participants yet.
    With --replications R: R independent studies, each its own database and export in --out.
    """
    from tqdm.auto import tqdm

    from hcsf.study.simulate import SimulationConfig, SimulationError, prepare, run_participants

    c = app_context(ctx)
    if replications is not None:
        if _db_on_command_line(ctx):
            raise SimulationError("--db does not apply with --replications: each replication "
                                  "writes its own DIR/rep-NNN/study.sqlite")  # fmt: skip
        _replicate(c, participants, seed, minutes_scale, workers, model, replications, out, ray)
        return
    if out is not None or ray is not None:
        raise SimulationError("--out and --ray apply only with --replications")
    if not c.settings.database_url:
        raise SimulationError(
            "simulate-study writes a whole synthetic study: name a new database with --db or "
            "HCSF_DATABASE_URL (never the lab's default database)"
        )
    if workers is not None and workers < 1:
        raise SimulationError(f"--workers must be at least 1, got {workers}")
    protocol_dir = c.settings.protocol_dir
    cfg = SimulationConfig(
        url=c.settings.url,
        protocol_dir=str(protocol_dir) if protocol_dir is not None else None,
        seed=seed,
        minutes_scale=minutes_scale,
        model_path=str(model) if model is not None else None,
    )
    prepared = prepare(cfg, participants)
    with tqdm(total=participants, desc="participants", unit="p", disable=quiet) as bar:
        outcomes = run_participants(prepared, workers=workers, on_done=lambda _: bar.update())
    failed = [o for o in outcomes if o.error]
    for o in failed:
        typer.echo(f"{o.code}: {o.error}", err=True)
    sizes: dict[str, int] = {}
    for o in outcomes:
        sizes[o.group] = sizes.get(o.group, 0) + 1
    runs = sum(len(o.sessions) for o in outcomes)
    typer.echo(
        f"simulated {len(outcomes) - len(failed)} of {len(outcomes)} participants "
        f"({', '.join(f'{g} {n}' for g, n in sizes.items())}): {runs} sessions, "
        f"{sum(o.answers for o in outcomes)} answers in {c.engine.url.render_as_string(hide_password=True)}"
    )
    if failed:
        raise HcsfError(
            f"{len(failed)} participants failed ({', '.join(o.code for o in failed)}); "
            "the others are stored"
        )


def _db_on_command_line(ctx: typer.Context) -> bool:
    """Whether ``--db`` was typed on this command line (not only set in HCSF_DATABASE_URL)."""
    from hcsf.cli.options import Invocation

    given = ctx.ensure_object(Invocation).options[0]
    return given is not None and given != os.environ.get("HCSF_DATABASE_URL")


def _replicate(
    c, participants: int, seed: int, minutes_scale: float, workers: int | None,
    model: Path | None, replications: int, out: Path | None, ray: str | None,
) -> None:  # fmt: skip
    """`simulate-study --replications R --out DIR`: R studies as tasks (local or on Ray)."""
    from hcsf.study.replications import plan, run_replication, write_summary
    from hcsf.study.simulate import SimulationError
    from hcsf.tasks import check_reachable, map_tasks, ray_address_of, worker_count

    if out is None:
        raise SimulationError("--replications writes a folder per study: name it with --out DIR")
    address = ray_address_of(ray)
    folder = c.settings.protocol_dir  # absolute paths: a task's working folder is its own
    protocol_dir = str(folder.resolve()) if folder is not None else None
    model_path = str(model.resolve()) if model is not None else None
    jobs = plan(seed, replications, participants, out, protocol_dir=protocol_dir,
                minutes_scale=minutes_scale, model_path=model_path)  # fmt: skip
    if address is not None:
        check_reachable(address)  # before the folder is made: nothing started
    else:
        worker_count(workers, replications)
    out.mkdir(parents=True, exist_ok=True)
    outcomes = map_tasks(run_replication, jobs, workers=workers, ray_address=address)
    summary = write_summary(out, outcomes)
    for o in outcomes:
        failed = f", failed {' '.join(o.failed)}" if o.failed else ""
        typer.echo(f"{out / f'rep-{o.replication:03d}'}: seed {o.seed}, {o.participants} "
                   f"participants, {o.sessions} sessions, {o.answers} answers{failed}")  # fmt: skip
    where = f"Ray at {address}" if address else "local processes"
    typer.echo(f"simulated {len(outcomes)} replications on {where}: {summary}")
    failed = [o.replication for o in outcomes if o.failed]
    if failed:
        raise HcsfError(f"replications {', '.join(map(str, failed))} had failed participants "
                        "(replications.csv names them); everything else is stored")  # fmt: skip


COMMANDS = (("demo", demo_command), ("simulate-study", simulate_study_command))

"""`hcsf power`: how many participants, by simulation from a pilot export (docs/power.md).

The analysis package reads the pilot, fits it and judges every simulated study; this
module checks the inputs through it, maps its studies with `hcsf.tasks.map_tasks` (local
processes, or a Ray cluster with ``--ray``/``RAY_ADDRESS``) and prints where each claim
reaches 80%.
"""

from __future__ import annotations

from pathlib import Path

import typer

from hcsf import __version__
from hcsf.errors import HcsfError


def power_command(
    pilot: Path = typer.Option(..., "--from", help="Pilot export folder (docs/data-format.md)."),
    participants: str = typer.Option(
        "30,45,60,83", "--participants", help="Study sizes to simulate, comma-separated."
    ),
    studies: int = typer.Option(1000, "--studies", help="Simulated studies per size."),
    seed: int = typer.Option(0, "--seed", help="Seed of the whole run (SeedSequence)."),
    effect: list[str] = typer.Option(
        [],
        "--effect",
        metavar="METRIC=DELTA",
        help="Assumed HCSF-minus-other difference of a metric (its unit); repeatable.",
    ),
    workers: int = typer.Option(None, "--workers", help="Local processes (default: one per core)."),
    ray: str = typer.Option(
        None, "--ray", envvar="RAY_ADDRESS", metavar="ADDRESS", help="Run the studies on Ray."
    ),
    out: Path = typer.Option(..., "--out", help="Folder to write power.csv and the rest into."),
    no_static: bool = typer.Option(False, "--no-static", help="Skip the PNG/SVG figure."),
) -> None:
    """Probability of each claim's verdict per study size, simulated from a pilot."""
    from hcsf_analysis.export_folder import ExportError, check_export_folder

    if out.exists() and not out.is_dir():
        raise HcsfError(f"--out {out}: exists and is not a folder")
    try:
        check_export_folder(pilot)
    except ExportError as e:
        raise HcsfError(str(e)) from None
    from hcsf.tasks import check_reachable, map_tasks, ray_address_of, worker_count
    from hcsf_analysis.power.run import finish, prepare
    from hcsf_analysis.power.simulate import run_batch, study_batches

    if workers is not None:
        worker_count(workers, 1)  # a bad count is refused before the pilot is read
    address = ray_address_of(ray)
    if address is not None:
        check_reachable(address)  # an unreachable cluster is refused before the pilot is fitted
    try:
        plan = prepare(pilot, participants, studies, seed, effect)
    except ExportError as e:
        raise HcsfError(str(e)) from None
    typer.echo(
        f"{len(plan.tasks)} studies ({studies} per size: {participants}) from a pilot of "
        f"{sum(plan.pilot.group_sizes.values())} participants"
    )
    batches = map_tasks(run_batch, study_batches(plan.tasks), workers=workers,
                        ray_address=address)  # fmt: skip
    outcomes = [o for batch in batches for o in batch]
    result = finish(plan, outcomes, out, not no_static, {"hcsf": __version__})
    for claim, n in result.needed.items():
        typer.echo(f"{claim}: {'80% at N = ' + str(n) if n else '80% not reached'}")
    for note in result.notes:
        typer.echo(note)
    typer.echo(f"-> {out / 'power.csv'}, {out / 'power.html'}, {out / 'preregistration.md'}")


COMMANDS = (("power", power_command),)

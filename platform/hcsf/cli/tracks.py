"""`hcsf track`: load and validate a race track file, and summarise it."""

from __future__ import annotations

from pathlib import Path

import typer

from hcsf.cli.options import command_group
from hcsf.errors import HcsfError

group = command_group("Race tracks: load, validate, summarise.")


@group.command("info")
def track_info(
    file: Path = typer.Argument(
        None, help="TUMFTM or assetto_corsa_gym CSV; default: the built-in circuit."
    ),
    reference: Path = typer.Option(
        None, "--reference", help="Racing-line file (x_m,y_m or pos_x,pos_y)."
    ),
) -> None:
    """Validate a track and print its length, widths, corners and an expert lap."""
    from hcsf.sim.info import describe_track
    from hcsf.sim.track_io import TrackFileError, default_circuit, load_track

    try:
        track = default_circuit() if file is None else load_track(file, reference)
    except TrackFileError as e:
        raise HcsfError(str(e)) from None
    for line in describe_track(track).lines():
        typer.echo(line)

"""The `hcsf` command line: the composition root; nothing else imports it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from hcsf import __version__

app = typer.Typer(no_args_is_help=True, add_completion=False, help="HCSF Study platform.")
track_app = typer.Typer(no_args_is_help=True, help="Race tracks: load, validate, summarise.")
app.add_typer(track_app, name="track")


@app.command()
def version() -> None:
    """Print the installed version."""
    typer.echo(__version__)


@track_app.command("info")
def track_info(
    file: Annotated[
        Path | None,
        typer.Argument(help="TUMFTM or assetto_corsa_gym CSV; default: the built-in circuit."),
    ] = None,
    reference: Annotated[
        Path | None,
        typer.Option("--reference", help="Racing-line file (x_m,y_m or pos_x,pos_y)."),
    ] = None,
) -> None:
    """Validate a track and print its length, widths, corners and an expert lap."""
    from hcsf.sim.info import describe_track
    from hcsf.sim.track_io import TrackFileError, default_circuit, load_track

    try:
        track = default_circuit() if file is None else load_track(file, reference)
    except TrackFileError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    for line in describe_track(track).lines():
        typer.echo(line)


if __name__ == "__main__":
    app()

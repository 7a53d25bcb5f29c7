"""The `hcsf` command line: the composition root; nothing else imports it."""

from __future__ import annotations

import typer

from hcsf import __version__

app = typer.Typer(no_args_is_help=True, add_completion=False, help="HCSF Study platform.")


@app.command()
def version() -> None:
    """Print the installed version."""
    typer.echo(__version__)

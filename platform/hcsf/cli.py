"""The `hcsf` command line: the composition root; nothing else imports it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from hcsf import __version__

app = typer.Typer(no_args_is_help=True, add_completion=False, help="HCSF Study platform.")


@app.command()
def version() -> None:
    """Print the installed version."""
    typer.echo(__version__)


@app.command()
def analyze(
    export_dir: Annotated[Path, typer.Argument(help="Export folder (docs/data-format.md).")],
    out: Annotated[Path, typer.Option("--out", help="Report folder to write.")],
    no_static: Annotated[bool, typer.Option("--no-static", help="Skip PNG/SVG export.")] = False,
    ss_type: Annotated[int, typer.Option("--ss-type", help="Mixed ANOVA SS type: 3 or 2.")] = 3,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
) -> None:
    """Analyse a study export: statistics, tables, figures and index.html."""
    from hcsf_analysis.load import ExportError
    from hcsf_analysis.procedure import ProcedureConfig
    from hcsf_analysis.report import ReportConfig
    from hcsf_analysis.report import analyze as run_analysis

    if ss_type not in (2, 3):
        typer.echo(f"--ss-type must be 2 or 3, got {ss_type}", err=True)
        raise typer.Exit(2)
    cfg = ReportConfig(
        static=not no_static, progress=not quiet, procedure=ProcedureConfig(ss_type=ss_type)
    )
    try:
        result = run_analysis(export_dir, out, cfg)
    except ExportError as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(2) from exc
    except OSError as exc:  # e.g. the report folder cannot be written
        typer.echo(f"{exc.filename or out}: {exc.strerror or exc}", err=True)
        raise typer.Exit(2) from exc
    for hypothesis, verdict in result.hypotheses.items():
        typer.echo(f"{hypothesis}: {verdict}")
    typer.echo(
        f"{len(result.records)} tests, {len(result.figures)} figures, "
        f"{len(result.notes)} notes -> {result.folder / 'index.html'}"
    )


if __name__ == "__main__":
    app()

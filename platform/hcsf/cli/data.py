"""`hcsf export` (the study in the export format) and `hcsf analyze` (the report of an export
or of the database: docs/analysis.md)."""

from __future__ import annotations

from pathlib import Path

import typer

from hcsf import __version__
from hcsf.cli.options import app_context
from hcsf.errors import HcsfError


def export_command(
    ctx: typer.Context, directory: Path = typer.Argument(..., help="A new folder to write.")
) -> None:
    """Write the study to DIRECTORY in the export format (docs/data-format.md)."""
    from hcsf.store.export import export_study

    c = app_context(ctx)
    summary = export_study(c.ready_engine(), c.protocol.study.id, directory, c.settings.operator)
    for leftover in summary.removed:
        typer.echo(
            f"removed {leftover}: an unfinished export, left by an export that was stopped before it finished"
        )
    typer.echo(
        f"exported {summary.participants} participants, {summary.sessions} sessions, "
        f"{summary.steps} steps, {summary.events} events, {summary.responses} responses to {summary.path}"
    )


def analyze_command(
    ctx: typer.Context,
    export_dir: Path = typer.Argument(None, help="Export folder (docs/data-format.md)."),
    out: Path = typer.Option(..., "--out", help="Report folder to write."),
    from_db: bool = typer.Option(False, "--from-db", help="Analyse the study database instead."),
    no_static: bool = typer.Option(False, "--no-static", help="Skip PNG/SVG export."),
    ss_type: int = typer.Option(3, "--ss-type", help="Mixed ANOVA sums of squares: 3 or 2."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
    keep_export: Path = typer.Option(
        None, "--keep-export", help="With --from-db: write the export here and keep it."
    ),
) -> None:
    """Analyse a study: statistics, tables, figures and index.html (docs/analysis.md)."""
    import tempfile

    from hcsf_analysis.export_folder import ExportError, check_export_folder
    from hcsf_analysis.folder import ReportFolderError, check_target

    if ss_type not in (2, 3):
        raise HcsfError(f"--ss-type must be 2 or 3, got {ss_type}")
    if (export_dir is None) == (not from_db):
        raise HcsfError("give either EXPORT_DIR or --from-db")
    if keep_export is not None and not from_db:
        raise HcsfError("--keep-export goes with --from-db (an EXPORT_DIR is kept already)")
    try:  # before the analysis's imports (seconds): a wrong path is refused at once
        check_target(out, export_dir)
        if export_dir is not None:
            check_export_folder(export_dir)
    except (ExportError, ReportFolderError) as e:
        raise HcsfError(str(e)) from None

    from hcsf_analysis.procedure import ProcedureConfig
    from hcsf_analysis.report import ReportConfig
    from hcsf_analysis.report import analyze as run_analysis

    source = None
    if from_db:
        from hcsf.store.db import describe

        c = app_context(ctx)
        kept = "" if keep_export is not None else " (its export deleted after the analysis)"
        source = f"study database {describe(c.ready_engine())}{kept}"
    cfg = ReportConfig(
        static=not no_static,
        progress=not quiet,
        procedure=ProcedureConfig(ss_type=ss_type),
        source=source,
        software={"hcsf": __version__},
    )
    with tempfile.TemporaryDirectory(prefix="hcsf-analyze-") as tmp:
        try:
            if from_db:
                from hcsf.store.export import export_study

                target = keep_export if keep_export is not None else Path(tmp) / "export"
                export_dir = export_study(c.ready_engine(), c.protocol.study.id,
                                          target, c.settings.operator).path  # fmt: skip
            result = run_analysis(export_dir, out, cfg)
        except (ExportError, ReportFolderError) as e:
            raise HcsfError(str(e)) from None
    for hypothesis, verdict in result.hypotheses.items():
        typer.echo(f"{hypothesis}: {verdict}")
    typer.echo(
        f"{len(result.records)} tests, {len(result.figures)} figures, "
        f"{len(result.notes)} notes -> {result.folder / 'index.html'}"
    )


COMMANDS = (("export", export_command), ("analyze", analyze_command))

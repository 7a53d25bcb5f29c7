"""`hcsf audit`: read the audit trail and replay every allocation against it."""

from __future__ import annotations

import typer

from hcsf.cli.options import app_context, command_group
from hcsf.errors import HcsfError

group = command_group("Read and verify the audit trail.")


@group.command("log")
def audit_log(
    ctx: typer.Context, limit: int = typer.Option(50, help="How many of the newest rows.")
) -> None:
    """Print the newest audit rows."""
    from hcsf.services.overview import audit_page

    rows = audit_page(app_context(ctx).ready_engine(), limit)
    for r in reversed(rows):
        typer.echo(
            f"{r.id:>6} {r.at.isoformat(timespec='seconds')} {r.actor:<14} {r.action:<20} {r.detail}"
        )


@group.command("verify")
def audit_verify(ctx: typer.Context) -> None:
    """Replay every allocation from the stored seed, match assignments with their audit rows,
    and report every disagreement."""
    from hcsf.store.db import read_only
    from hcsf.store.models import Study
    from hcsf.study.assignment import verify_allocations

    c = app_context(ctx)
    with read_only(c.ready_engine()) as s:
        study = s.get(Study, c.protocol.study.id)
        problems = verify_allocations(s, c.protocol, study) if study else []
    for problem in problems:
        typer.echo(problem, err=True)
    if problems:
        raise HcsfError(f"audit verify found {len(problems)} problems (listed above)")
    typer.echo("every allocation replays from the stored seed and matches its audit row")

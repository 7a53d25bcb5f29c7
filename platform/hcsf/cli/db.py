"""`hcsf db`: create, upgrade, step down and inspect the study database (Alembic revisions)."""

from __future__ import annotations

import typer

from hcsf.cli.options import app_context, command_group

group = command_group("Create, upgrade and inspect the study database.")


@group.command("upgrade")
def db_upgrade(
    ctx: typer.Context, revision: str = typer.Argument("head", help="Target revision.")
) -> None:
    """Create the database or upgrade it to REVISION, keeping every row."""
    from hcsf.store import migrate

    c = app_context(ctx)
    before = migrate.current_revision(c.engine)
    migrate.upgrade(c.engine, revision)
    after = migrate.current_revision(c.engine)
    typer.echo(f"database {c.engine.url.render_as_string(hide_password=True)}: {before} -> {after}")


@group.command("downgrade")
def db_downgrade(
    ctx: typer.Context,
    revision: str = typer.Argument("-1", help="Target revision ('base' empties it)."),
    yes: bool = typer.Option(False, "--yes", help="Go ahead even if the step deletes rows."),
) -> None:
    """Step the schema down to REVISION (a SQLite file is backed up first).

    A step that would delete rows is refused without --yes, naming the tables and rows.
    """
    from hcsf.store import migrate

    c = app_context(ctx)
    migrate.require_exists(c.engine)
    before = migrate.current_revision(c.engine)
    backup = migrate.downgrade(c.engine, revision, confirm=yes)
    after = migrate.current_revision(c.engine)
    typer.echo(f"database: {before} -> {after}" + (f" (backup: {backup})" if backup else ""))


@group.command("current")
def db_current(ctx: typer.Context) -> None:
    """Print the database's revision and the newest one this version knows."""
    from hcsf.store import migrate

    c = app_context(ctx)
    migrate.require_exists(c.engine)
    typer.echo(f"current: {migrate.current_revision(c.engine)}  head: {migrate.head_revision()}")

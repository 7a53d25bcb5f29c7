"""`hcsf user`: the experimenters' accounts of the dashboard (add, list, disable)."""

from __future__ import annotations

import sys

import typer

from hcsf.cli.options import app_context, command_group

group = command_group("Experimenter accounts for the dashboard.")


def _read_password(from_stdin: bool) -> str:
    if from_stdin:
        return sys.stdin.readline().rstrip("\n")
    return typer.prompt("Password", hide_input=True, confirmation_prompt=True)


@group.command("add")
def user_add(
    ctx: typer.Context,
    username: str = typer.Argument(..., help="Login name, e.g. alice."),
    name: str = typer.Option("", "--name", help="Name shown on the dashboard."),
    password_stdin: bool = typer.Option(
        False, "--password-stdin", help="Read the password from the first line of stdin."
    ),
) -> None:
    """Create an experimenter account (asks for the password twice)."""
    from hcsf.store.accounts import add_experimenter, check_password, check_username
    from hcsf.store.db import transaction

    c = app_context(ctx)
    engine = c.ready_engine()
    check_username(username)
    password = check_password(_read_password(password_stdin))
    with transaction(engine) as s:
        add_experimenter(s, username, password, c.settings.operator, name)
    typer.echo(f"added experimenter {username}")


@group.command("list")
def user_list(ctx: typer.Context) -> None:
    """List experimenter accounts."""
    from hcsf.store.accounts import list_experimenters
    from hcsf.store.db import read_only

    with read_only(app_context(ctx).ready_engine()) as s:
        people = list_experimenters(s)
    typer.echo(f"{'username':<20}{'status':<10}{'created':<22}name")
    for p in people:
        status = "active" if p.active else "disabled"
        typer.echo(
            f"{p.username:<20}{status:<10}{p.created_at.isoformat(timespec='seconds'):<22}{p.display_name}"
        )
    typer.echo(f"{len(people)} experimenters")


@group.command("disable")
def user_disable(
    ctx: typer.Context, username: str = typer.Argument(..., help="The account to disable.")
) -> None:
    """Disable an account and end its logins (the row stays, for the audit trail)."""
    from hcsf.store.accounts import disable_experimenter
    from hcsf.store.db import transaction

    c = app_context(ctx)
    with transaction(c.ready_engine()) as s:
        disable_experimenter(s, username, c.settings.operator)
    typer.echo(f"disabled experimenter {username}")

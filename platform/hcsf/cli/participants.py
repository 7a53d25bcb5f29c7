"""`hcsf participant` (register, list), `hcsf assign` and `hcsf balance`."""

from __future__ import annotations

import typer

from hcsf.cli.options import app_context, command_group

group = command_group("Register and list participants.")


@group.command("add")
def participant_add(
    ctx: typer.Context,
    code: str = typer.Argument(..., help="Pseudonymous code, e.g. P001."),
    skill: int = typer.Option(..., "--skill", help="Driving experience, 1–5 (paper's scale)."),
) -> None:
    """Register a participant with a pseudonymous CODE and a skill level."""
    from hcsf.services.participants import register

    c = app_context(ctx)
    register(c.ready_engine(), c.protocol, code, skill, c.settings.operator)
    typer.echo(f"registered {code} (skill {skill}) in study {c.protocol.study.id}")


@group.command("list")
def participant_list(ctx: typer.Context) -> None:
    """List participants with their skill and group."""
    from hcsf.store.db import read_only
    from hcsf.store.participants import list_participants

    c = app_context(ctx)
    with read_only(c.ready_engine()) as s:
        rows = list_participants(s, c.protocol.study.id)
    typer.echo(f"{'code':<12}{'skill':>6}  {'group':<12}registered")
    for r in rows:
        typer.echo(f"{r.code:<12}{r.skill:>6}  {r.group or '-':<12}{r.registered_at}")
    typer.echo(f"{len(rows)} participants")


def assign_command(
    ctx: typer.Context,
    code: str = typer.Argument(..., help="The participant's code."),
    override_arm: str = typer.Option(None, "--override", help="Put the participant in this group."),
    reason: str = typer.Option(None, "--reason", help="Why (required with --override)."),
) -> None:
    """Allocate participant CODE to a group (concealed minimization), or override by hand."""
    from hcsf.services.participants import assign

    c = app_context(ctx)
    row = assign(c.ready_engine(), c.protocol, code, c.settings.operator, override_arm, reason)
    label = c.protocol.condition(row.arm).label
    typer.echo(f"{code} -> {row.arm} ({label})" + (" [override]" if row.kind == "override" else ""))


def balance_command(ctx: typer.Context) -> None:
    """Print the paper's Table I: n and skill per group, one-way ANOVA and Tukey HSD."""
    from hcsf.store.db import read_only
    from hcsf.study.balance import balance_labels, format_balance, study_balance

    c = app_context(ctx)
    with read_only(c.ready_engine()) as s:
        table = study_balance(s, c.protocol)
    typer.echo(format_balance(table, balance_labels(c.protocol)))


COMMANDS = (("assign", assign_command), ("balance", balance_command))

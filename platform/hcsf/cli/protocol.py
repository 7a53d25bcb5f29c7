"""`hcsf protocol`: validate and show the study protocol in use, and pin the study to another."""

from __future__ import annotations

from pathlib import Path

import typer

from hcsf.cli.options import app_context, command_group
from hcsf.errors import HcsfError

group = command_group("Validate and show the study protocol.")


@group.command("check")
def protocol_check(ctx: typer.Context) -> None:
    """Load and validate the protocol in use; print a one-line summary with its fingerprint."""
    from hcsf.protocol import fingerprint

    p = app_context(ctx).protocol
    sessions = ", ".join(f"{s.number}: {s.duration_min:g} min {s.condition}" for s in p.sessions)
    typer.echo(
        f"protocol {p.study.id} ok: conditions {', '.join(p.condition_codes)}; sessions {sessions}; "
        f"{len(p.questionnaire.items)} items; fingerprint {fingerprint(p.sha256())} "
        f"(from {p.source})"
    )


@group.command("show")
def protocol_show(
    ctx: typer.Context,
    as_json: bool = typer.Option(False, "--json", help="Print only the protocol's JSON."),
) -> None:
    """Say which protocol is in use (where from, its fingerprint, the study's pin), then print
    it as JSON."""
    import json

    in_use = app_context(ctx).protocol_in_use
    if not as_json:
        typer.echo(in_use.describe())
    typer.echo(json.dumps(in_use.protocol.to_json(), indent=2))


@group.command("adopt")
def protocol_adopt(
    ctx: typer.Context,
    directory: Path = typer.Argument(..., help="The protocol folder to pin the study to."),
    yes: bool = typer.Option(False, "--yes", help="Go ahead: the study's protocol changes."),
) -> None:
    """Pin the study to the protocol in DIRECTORY, participants or not (an audit row names the
    old and new fingerprints, the folder and who). Without --yes it says what would change and
    changes nothing; a folder that fails validation never replaces the pinned protocol."""
    from hcsf.protocol import fingerprint, load_protocol
    from hcsf.store.db import transaction
    from hcsf.store.studies import adopt_protocol

    c = app_context(ctx)
    protocol = load_protocol(directory)  # validated before the database is touched
    with transaction(c.ready_engine()) as s:
        done = adopt_protocol(s, protocol, c.settings.operator)
        was = (
            "a new study"
            if done.old_sha256 is None
            else f"protocol {fingerprint(done.old_sha256)} (from {done.old_source})"
        )
        now = f"protocol {fingerprint(done.new_sha256)} (from {done.new_source})"
        if done.changed and not yes:
            raise HcsfError(
                f"adopting {directory} would pin study {done.study_id!r} ({done.participants} "
                f"participants) to {now} in place of {was}; nothing was changed; rerun with "
                "--yes to go ahead"
            )
    if not done.changed:
        typer.echo(f"study {done.study_id} is pinned to {was} already; nothing changed")
    else:
        typer.echo(f"study {done.study_id} ({done.participants} participants) now pinned to "
                   f"{now}, in place of {was}")  # fmt: skip

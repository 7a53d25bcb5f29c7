"""`hcsf` itself: its global options, the commands and groups of the other modules, and `main`.

Every error is one line on stderr with exit code 2, and a command that fails changes nothing in
the database (one transaction per command).
"""

from __future__ import annotations

import gc
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from hcsf import __version__
from hcsf.cli.audit import group as audit_group
from hcsf.cli.data import COMMANDS as DATA_COMMANDS
from hcsf.cli.db import group as db_group
from hcsf.cli.monitor import COMMANDS as MONITOR_COMMANDS
from hcsf.cli.options import Group, Invocation
from hcsf.cli.participants import COMMANDS as PARTICIPANT_COMMANDS
from hcsf.cli.participants import group as participant_group
from hcsf.cli.power import COMMANDS as POWER_COMMANDS
from hcsf.cli.protocol import group as protocol_group
from hcsf.cli.serve import COMMANDS as SERVE_COMMANDS
from hcsf.cli.sessions import group as session_group
from hcsf.cli.simulation import COMMANDS as SIMULATION_COMMANDS
from hcsf.cli.tracks import group as track_group
from hcsf.cli.users import group as user_group
from hcsf.errors import HcsfError

if TYPE_CHECKING:
    from hcsf.context import AppContext

try:  # typer ≥ 0.20 carries its own copy of click
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover - older typer on plain click
    from click import exceptions as click_exceptions

app = typer.Typer(
    cls=Group,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="HCSF Study: run the human-centered safety filter user study end to end.",
)


@app.callback()
def main_options(
    ctx: typer.Context,
    database_url: str = typer.Option(
        None,
        "--db",
        envvar="HCSF_DATABASE_URL",
        help="Database URL (default: SQLite in the data dir).",
    ),
    protocol_dir: str = typer.Option(
        None,
        "--protocol",
        envvar="HCSF_PROTOCOL_DIR",
        metavar="<path>",
        help="Folder holding protocol.toml.",
    ),
    operator: str = typer.Option(None, "--operator", envvar="HCSF_OPERATOR", help="Who is acting."),
) -> None:
    """HCSF Study platform."""
    invocation = ctx.ensure_object(Invocation)
    given = Path(protocol_dir) if protocol_dir is not None else None
    invocation.options = (database_url, given, operator)
    ctx.call_on_close(invocation.close)


def version() -> None:
    """Print the installed version."""
    typer.echo(__version__)


COMMANDS = (
    ("version", version),
    *PARTICIPANT_COMMANDS,
    *DATA_COMMANDS,
    *POWER_COMMANDS,
    *SIMULATION_COMMANDS,
    *MONITOR_COMMANDS,
    *SERVE_COMMANDS,
)
"""The commands of `hcsf` itself, in the order `hcsf --help` lists them (before the groups)."""
GROUPS = (
    ("db", db_group),
    ("participant", participant_group),
    ("protocol", protocol_group),
    ("audit", audit_group),
    ("track", track_group),
    ("user", user_group),
    ("session", session_group),
)
"""The command groups, in the order `hcsf --help` lists them."""
for _name, _command in COMMANDS:
    app.command(_name)(_command)
for _name, _group in GROUPS:
    app.add_typer(_group, name=_name)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app; report any error as one line with exit code 2."""
    command = typer.main.get_command(app)
    invocation = Invocation()
    try:
        result = command.main(args=argv, prog_name="hcsf", standalone_mode=False, obj=invocation)
    except typer.Exit as e:
        return e.exit_code
    except click_exceptions.NoArgsIsHelpError as e:
        typer.echo(e.ctx.get_help() if e.ctx else e.format_message())
        return 0
    except click_exceptions.ClickException as e:
        typer.echo(f"error: {e.format_message()}", err=True)
        return 2
    except typer.Abort:
        typer.echo("error: aborted", err=True)
        return 2
    except HcsfError as e:
        typer.echo(f"error: {e}", err=True)
        return 2
    except OSError as e:
        typer.echo(f"error: {e.strerror or e}: {e.filename or ''}".rstrip(": "), err=True)
        return 2
    except Exception as e:
        message = _database_error(e, invocation.app)
        if message is None:
            raise
        typer.echo(f"error: {message}", err=True)
        return 2
    return result if isinstance(result, int) else 0


def _database_error(e: Exception, app_context: AppContext | None) -> str | None:
    """The one-line message of a database error, naming the database and the cause; None
    when `e` is none. Checked without importing SQLAlchemy: a command that never loaded it
    raised none of its errors."""
    exc = sys.modules.get("sqlalchemy.exc")
    if exc is None:
        return None
    if isinstance(e, exc.IntegrityError):
        return f"the database refused the change: {str(e.orig).splitlines()[0]}"
    if isinstance(e, exc.DBAPIError):
        from hcsf.settings import Settings
        from hcsf.store.db import explain

        settings = app_context.settings if app_context is not None else Settings()
        return explain(e, settings.url)
    return None


def entry() -> None:
    """The `hcsf` console script: run `main` and exit with its code, skipping the
    interpreter's final garbage collection (a full pass over every object the imports made,
    about 0.3 s of a short command on a lab PC; the OS frees the memory anyway).

    Every command has closed its files and committed or rolled back its transaction before
    `main` returns, so the collection has nothing left to finalise."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    gc.freeze()
    sys.exit(code)

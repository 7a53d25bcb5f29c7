"""Schema migrations through Alembic: upgrade, downgrade, and the revision check every command makes.

Alembic is imported only by the commands that change the schema: the check every command
makes (`require_head`) reads the `alembic_version` table and the revision files' headers
directly, which costs milliseconds where importing Alembic costs a good part of a second.
"""

from __future__ import annotations

import os
import re
import sqlite3
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy import Connection, Engine, inspect, text

from hcsf.store.db import DatabaseError, database_errors, describe, snapshot, sqlite_path

if TYPE_CHECKING:
    from alembic.config import Config

VERSION_TABLE = "alembic_version"
"""Where Alembic keeps the database's revision (its default name, in the default schema)."""

_ASSIGNMENT = r"^{name}\s*(?::[^=]*)?=\s*(?:None|[\"']([^\"']*)[\"'])\s*$"
_REVISION = re.compile(_ASSIGNMENT.format(name="revision"), re.MULTILINE)
_DOWN_REVISION = re.compile(_ASSIGNMENT.format(name="down_revision"), re.MULTILINE)


class DowngradeRefused(DatabaseError):
    """A downgrade would delete rows and was not confirmed."""


def migrations_dir() -> Path:
    """HCSF_MIGRATIONS_DIR, else the packaged ones: the top-level migrations/ of the source tree,
    carried into the wheel as the package ``hcsf.store.migrations`` (setup.py)."""
    env = os.environ.get("HCSF_MIGRATIONS_DIR")
    return Path(env) if env else Path(str(resources.files("hcsf.store.migrations")))


def _config() -> Config:
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(migrations_dir()))
    return config


def revision_graph() -> dict[str, str | None]:
    """Each revision in migrations/versions/ and the one it revises, read from the files' headers.

    The same `revision` / `down_revision` assignments Alembic reads, without importing it
    (a test checks the head against Alembic's own ScriptDirectory).
    """
    graph: dict[str, str | None] = {}
    for file in sorted((migrations_dir() / "versions").glob("[!_]*.py")):
        source = file.read_text(encoding="utf-8")
        revision, down = _REVISION.search(source), _DOWN_REVISION.search(source)
        if revision is None or down is None or not revision.group(1):
            raise DatabaseError(f"{file}: not a revision file (no `revision` / `down_revision`)")
        graph[revision.group(1)] = down.group(1)
    return graph


def head_revision() -> str:
    """The newest revision in migrations/: the one no other revision revises."""
    graph = revision_graph()
    heads = sorted(set(graph) - set(graph.values()))
    if len(heads) != 1:
        raise DatabaseError(
            f"migrations in {migrations_dir()} have {len(heads)} heads ({', '.join(heads) or 'none'})"
            "; this installation is broken"
        )
    return heads[0]


def current_revision(engine: Engine) -> str | None:
    """The revision the database is at, or None for an empty or missing one (takes no write lock)."""
    path = sqlite_path(engine)
    if path is not None and not path.exists():
        return None
    with database_errors(engine), snapshot(engine).connect() as conn:
        if not inspect(conn).has_table(VERSION_TABLE):
            return None
        rows = conn.execute(text(f"SELECT version_num FROM {VERSION_TABLE}")).scalars().all()
    if len(rows) > 1:
        raise DatabaseError(f"the database records several revisions ({', '.join(sorted(rows))})")
    return rows[0] if rows else None


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Bring the schema up to `revision`, keeping every row; creates a missing SQLite file."""
    path = sqlite_path(engine)
    if path is not None and not path.exists():
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.touch(exist_ok=False)  # an empty file is an empty SQLite database
        except OSError as err:
            raise DatabaseError(f"cannot create the database {path}: {err.strerror}") from err
    from alembic import command

    config = _config()
    with database_errors(engine), engine.begin() as conn:
        config.attributes["connection"] = conn
        command.upgrade(config, revision)


def _run_downgrade(conn: Connection, revision: str) -> None:
    from alembic import command

    config = _config()
    config.attributes["connection"] = conn
    command.downgrade(config, revision)


def _row_counts(conn: Connection) -> dict[str, int]:
    names = sorted(set(inspect(conn).get_table_names()) - {"alembic_version"})
    return {t: conn.execute(text(f'SELECT count(*) FROM "{t}"')).scalar_one() for t in names}


def _losses(before: dict[str, int], after: dict[str, int]) -> dict[str, tuple[int, int]]:
    """{table: (rows before, rows after)} for every table that lost rows (a dropped one has 0)."""
    return {t: (n, after.get(t, 0)) for t, n in before.items() if n > 0 and after.get(t, 0) < n}


def backup_name(engine: Engine, tag: str) -> str | None:
    """Where backup_sqlite(engine, tag) will write, with the time stamp as a pattern."""
    path = sqlite_path(engine)
    return None if path is None else str(path.with_name(f"{path.name}.{tag}-<UTC time>"))


def format_losses(losses: dict[str, tuple[int, int]]) -> str:
    """`step (360000 rows), session_run (40 rows)`; a table that stays says how many go."""
    return ", ".join(
        f"{t} ({n} rows)" if left == 0 else f"{t} ({n - left} of {n} rows)"
        for t, (n, left) in losses.items()
    )


def downgrade(engine: Engine, revision: str = "-1", *, confirm: bool = False) -> Path | None:
    """Step the schema down to `revision`; a SQLite file is first backed up beside itself.

    A step that would delete rows is refused unless `confirm`, naming the tables, their rows
    and where the backup goes (PostgreSQL: that there is no automatic backup). What a step
    deletes is found by counting rows before and after it in one transaction, which is
    rolled back on refusal (SQLite and PostgreSQL both undo DDL): no list per revision.
    """
    with database_errors(engine), engine.connect() as conn, conn.begin():
        before = _row_counts(conn)
        _run_downgrade(conn, revision)
        losses = _losses(before, _row_counts(conn))
        if losses and not confirm:
            where = backup_name(engine, "pre-downgrade")
            backup = (
                f"the database is first copied to {where}"
                if where
                else "there is no automatic backup of a PostgreSQL database: take one with "
                "pg_dump first"
            )
            raise DowngradeRefused(
                f"downgrading {describe(engine)} to {revision} would delete "
                f"{format_losses(losses)}; nothing was changed; rerun with --yes to go ahead "
                f"({backup})"
            )
        # The copy reads the last committed state, i.e. the schema before this step.
        return backup_sqlite(engine, "pre-downgrade")


def backup_sqlite(engine: Engine, tag: str) -> Path | None:
    """Copy a SQLite database (consistently, via the backup API) to FILE.TAG-TIMESTAMP."""
    path = sqlite_path(engine)
    if path is None or not path.exists():
        return None
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%fZ")
    target = path.with_name(f"{path.name}.{tag}-{stamp}")
    src, dst = sqlite3.connect(path), sqlite3.connect(target)
    try:
        src.backup(dst)
    finally:
        src.close()
        dst.close()
    return target


def require_exists(engine: Engine) -> None:
    """Refuse a SQLite file that does not exist (creating nothing)."""
    path = sqlite_path(engine)
    if path is not None and not path.exists():
        raise DatabaseError(f"no study database at {path}; run `hcsf db upgrade` to create it")


def require_head(engine: Engine) -> None:
    """Refuse to work on a database that is missing or not at the newest revision."""
    require_exists(engine)
    current, head = current_revision(engine), head_revision()
    if current is None:
        raise DatabaseError(
            f"the database {describe(engine)} has no schema yet; run `hcsf db upgrade`"
        )
    if current != head:
        raise DatabaseError(
            f"the database {describe(engine)} is at revision {current}, this version needs {head}; "
            "run `hcsf db upgrade` (your data is kept)"
        )

"""Schema migrations through Alembic: upgrade, downgrade, and the revision check every command makes."""

from __future__ import annotations

import os
import sqlite3
from datetime import UTC, datetime
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Connection, Engine, inspect, text

from hcsf.store.db import DatabaseError, database_errors, describe, snapshot, sqlite_path


class DowngradeRefused(DatabaseError):
    """A downgrade would delete rows and was not confirmed."""

#: The Alembic environment and revisions, shipped in the package beside this module.
PACKAGED_MIGRATIONS = Path(__file__).resolve().with_name("migrations")


def migrations_dir() -> Path:
    """HCSF_MIGRATIONS_DIR, else the migrations shipped in the package (hcsf/store/migrations)."""
    env = os.environ.get("HCSF_MIGRATIONS_DIR")
    return Path(env) if env else PACKAGED_MIGRATIONS


def _config() -> Config:
    config = Config()
    config.set_main_option("script_location", str(migrations_dir()))
    return config


def head_revision() -> str:
    """The newest revision in the migrations."""
    return ScriptDirectory.from_config(_config()).get_current_head()


def current_revision(engine: Engine) -> str | None:
    """The revision the database is at, or None for an empty or missing one (takes no write lock)."""
    path = sqlite_path(engine)
    if path is not None and not path.exists():
        return None
    with database_errors(engine), snapshot(engine).connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Bring the schema up to `revision`, keeping every row; creates a missing SQLite file."""
    path = sqlite_path(engine)
    if path is not None and not path.exists():
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.touch(exist_ok=False)  # an empty file is an empty SQLite database
        except OSError as err:
            raise DatabaseError(f"cannot create the database {path}: {err.strerror}") from err
    config = _config()
    with database_errors(engine), engine.begin() as conn:
        config.attributes["connection"] = conn
        command.upgrade(config, revision)


def _run_downgrade(conn: Connection, revision: str) -> None:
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

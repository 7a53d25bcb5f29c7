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
from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy import Engine, inspect, text

from hcsf.store.db import DatabaseError, sqlite_path

if TYPE_CHECKING:
    from alembic.config import Config

VERSION_TABLE = "alembic_version"
"""Where Alembic keeps the database's revision (its default name, in the default schema)."""

_ASSIGNMENT = r"^{name}\s*(?::[^=]*)?=\s*(?:None|[\"']([^\"']*)[\"'])\s*$"
_REVISION = re.compile(_ASSIGNMENT.format(name="revision"), re.MULTILINE)
_DOWN_REVISION = re.compile(_ASSIGNMENT.format(name="down_revision"), re.MULTILINE)


def migrations_dir() -> Path:
    """HCSF_MIGRATIONS_DIR, else the repository's migrations/ next to platform/."""
    env = os.environ.get("HCSF_MIGRATIONS_DIR")
    return Path(env) if env else Path(__file__).resolve().parents[3] / "migrations"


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
    for file in sorted((migrations_dir() / "versions").glob("*.py")):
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
    """The revision the database is at, or None for an empty database (no `alembic_version` row)."""
    with engine.execution_options(hcsf_begin="DEFERRED").connect() as conn:  # a read: no write lock
        if not inspect(conn).has_table(VERSION_TABLE):
            return None
        rows = conn.execute(text(f"SELECT version_num FROM {VERSION_TABLE}")).scalars().all()
    if len(rows) > 1:
        raise DatabaseError(f"the database records several revisions ({', '.join(sorted(rows))})")
    return rows[0] if rows else None


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Bring the schema up to `revision`, keeping every row."""
    from alembic import command

    config = _config()
    with engine.begin() as conn:
        config.attributes["connection"] = conn
        command.upgrade(config, revision)


def downgrade(engine: Engine, revision: str = "-1") -> Path | None:
    """Step the schema down to `revision`; a SQLite file is first backed up beside itself."""
    from alembic import command

    backup = backup_sqlite(engine, "pre-downgrade")
    config = _config()
    with engine.begin() as conn:
        config.attributes["connection"] = conn
        command.downgrade(config, revision)
    return backup


def backup_sqlite(engine: Engine, tag: str) -> Path | None:
    """Copy a SQLite database (consistently, via the backup API) to FILE.TAG-TIMESTAMP."""
    path = sqlite_path(engine)
    if path is None or not path.exists():
        return None
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%fZ")
    target = path.with_name(f"{path.name}.{tag}-{stamp}")
    with sqlite3.connect(path) as src, sqlite3.connect(target) as dst:
        src.backup(dst)
    return target


def require_head(engine: Engine) -> None:
    """Refuse to work on a database that is missing or not at the newest revision."""
    path = sqlite_path(engine)
    if path is not None and not path.exists():
        raise DatabaseError(f"no study database at {path}; run `hcsf db upgrade` to create it")
    current, head = current_revision(engine), head_revision()
    if current is None:
        raise DatabaseError("the database has no schema yet; run `hcsf db upgrade`")
    if current != head:
        raise DatabaseError(
            f"the database is at revision {current}, this version needs {head}; "
            "run `hcsf db upgrade` (your data is kept)"
        )

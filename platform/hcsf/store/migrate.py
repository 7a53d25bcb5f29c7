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
from sqlalchemy import Engine

from hcsf.store.db import DatabaseError, sqlite_path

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
    """The revision the database is at, or None for an empty database."""
    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Bring the schema up to `revision`, keeping every row."""
    config = _config()
    with engine.begin() as conn:
        config.attributes["connection"] = conn
        command.upgrade(config, revision)


def downgrade(engine: Engine, revision: str = "-1") -> Path | None:
    """Step the schema down to `revision`; a SQLite file is first backed up beside itself."""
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

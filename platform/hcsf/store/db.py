"""Engines and sessions: SQLite with safe pragmas on every connection, or PostgreSQL."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import Connection, Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

from hcsf.errors import HcsfError

SQLITE_PRAGMAS = (
    "PRAGMA journal_mode=WAL",
    "PRAGMA synchronous=FULL",
    "PRAGMA foreign_keys=ON",
    "PRAGMA busy_timeout=10000",
)


class DatabaseError(HcsfError):
    """The database is missing, unreachable or at the wrong revision."""


def _set_sqlite_pragmas(dbapi_connection, _record) -> None:
    cursor = dbapi_connection.cursor()
    for pragma in SQLITE_PRAGMAS:
        cursor.execute(pragma)
    cursor.close()


def _sqlite_begin(conn: Connection) -> None:
    # pysqlite defers BEGIN; take the write lock up front so concurrent writers queue on busy_timeout
    # instead of failing on a lock upgrade.
    # Read-only work (exports, reports) asks for a snapshot instead: read_only(engine).
    mode = conn.get_execution_options().get("hcsf_begin", "IMMEDIATE")
    conn.exec_driver_sql(f"BEGIN {mode}")


def make_engine(url: str, *, create_dir: bool = True) -> Engine:
    """An engine for `url`; SQLite gets WAL, synchronous=FULL, foreign keys and a busy timeout."""
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite":
        if parsed.database and parsed.database != ":memory:" and create_dir:
            Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url, connect_args={"isolation_level": None})
        event.listen(engine, "connect", _set_sqlite_pragmas)
        event.listen(engine, "begin", _sqlite_begin)
        return engine
    if parsed.get_backend_name() == "postgresql":
        if parsed.drivername == "postgresql":
            url = str(parsed.set(drivername="postgresql+psycopg"))
        return create_engine(url, pool_pre_ping=True)
    raise DatabaseError(f"unsupported database URL {parsed.render_as_string(hide_password=True)!r}")


def sqlite_path(engine: Engine) -> Path | None:
    """The file behind a SQLite engine, or None for other databases."""
    if engine.url.get_backend_name() != "sqlite" or engine.url.database in (None, "", ":memory:"):
        return None
    return Path(engine.url.database)


@contextmanager
def transaction(engine: Engine) -> Iterator[Session]:
    """One ORM session in one transaction: committed on success, rolled back on any error."""
    factory = sessionmaker(engine, expire_on_commit=False)
    with factory() as session, session.begin():
        yield session


@contextmanager
def read_only(engine: Engine) -> Iterator[Session]:
    """One ORM session on a consistent snapshot that never blocks writers (SQLite: BEGIN DEFERRED)."""
    snapshot = engine.execution_options(hcsf_begin="DEFERRED")
    factory = sessionmaker(snapshot, expire_on_commit=False)
    with factory() as session, session.begin():
        yield session

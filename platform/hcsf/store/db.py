"""Engines and sessions: SQLite with safe pragmas on every connection, or PostgreSQL.

A SQLite engine never creates a file or a folder: only `hcsf.store.migrate.upgrade` does.
A file or folder the process cannot write is opened read-only, so listings and checks
still work; every failure is a DatabaseError naming the file (or the URL) and the cause, and
on a filesystem that is (nearly) full, how much room is left.
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import quote

from sqlalchemy import Connection, Engine, create_engine, event
from sqlalchemy import exc as sa_exc
from sqlalchemy.engine import URL, make_url
from sqlalchemy.orm import Session, sessionmaker

from hcsf.errors import HcsfError

BUSY_TIMEOUT_S = 60
"""How long a writer waits for another writer's lock before giving up (SQLite)."""

SQLITE_PRAGMAS = ("PRAGMA journal_mode=WAL", "PRAGMA synchronous=FULL", "PRAGMA foreign_keys=ON")
READ_ONLY_PRAGMAS = ("PRAGMA foreign_keys=ON", "PRAGMA query_only=ON")
NOTHING_WRITTEN = "nothing was written, so the command can be rerun"
SPARE_PAGES = 64
"""Pages a closing write may use beyond a connection's `PRAGMA max_page_count` (SQLite's own
size limit): closing a session run must not fail for want of the few pages it needs."""
MAX_PAGE_COUNT = 4294967294
"""SQLite's largest page limit (its default)."""
NEARLY_FULL_BYTES = 1024 * 1024
"""Below this much free space, a database error also says how full the filesystem is."""


class DatabaseError(HcsfError):
    """The database is missing, unreachable, read-only, locked or at the wrong revision."""


def _sqlite_begin(conn: Connection) -> None:
    # pysqlite defers BEGIN; take the write lock up front so concurrent writers queue on busy_timeout
    # instead of failing on a lock upgrade.
    # Read-only work (exports, reports, the revision check) asks for a snapshot: read_only(engine).
    mode = conn.get_execution_options().get("hcsf_begin", "IMMEDIATE")
    conn.exec_driver_sql(f"BEGIN {mode}")


def _writable(path: Path) -> bool:
    return os.access(path, os.W_OK)


def sqlite_open_mode(path: Path) -> str:
    """The sqlite3 URI query that opens `path`: read-write, or read-only when it cannot be written.

    A read-only WAL file whose folder is read-only too and holds no -wal file cannot change
    under us, and SQLite can read it only as `immutable` (it cannot create the -shm file).
    """
    if _writable(path) and _writable(path.parent):
        return "mode=rw"
    wal = path.with_name(path.name + "-wal")
    if not _writable(path.parent) and not wal.exists():
        return "mode=ro&immutable=1"
    return "mode=ro"


def _sqlite_connector(path: Path):
    """A DB-API connect function for `path` that never creates the file."""

    def connect() -> sqlite3.Connection:
        absolute = Path(os.path.abspath(path))
        mode = sqlite_open_mode(absolute)
        conn = sqlite3.connect(
            f"file:{quote(str(absolute))}?{mode}",
            uri=True,
            timeout=BUSY_TIMEOUT_S,
            isolation_level=None,
            check_same_thread=False,  # the step writer's thread; the pool hands out one at a time
        )
        # The busy timeout first: switching to WAL may itself wait for another writer.
        conn.execute(f"PRAGMA busy_timeout={BUSY_TIMEOUT_S * 1000}")
        for pragma in SQLITE_PRAGMAS if mode == "mode=rw" else READ_ONLY_PRAGMAS:
            conn.execute(pragma)
        return conn

    return connect


def make_engine(url: str) -> Engine:
    """An engine for `url`; SQLite gets WAL, synchronous=FULL, foreign keys and a busy timeout."""
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite":
        path = _file_of(parsed)
        if path is None:  # in-memory
            engine = create_engine(url, connect_args={"isolation_level": None})
        else:
            engine = create_engine(url, creator=_sqlite_connector(path))
        event.listen(engine, "begin", _sqlite_begin)
        return engine
    if parsed.get_backend_name() == "postgresql":
        if parsed.drivername == "postgresql":
            url = str(parsed.set(drivername="postgresql+psycopg"))
        return create_engine(url, pool_pre_ping=True)
    raise DatabaseError(f"unsupported database URL {parsed.render_as_string(hide_password=True)!r}")


def _file_of(url: URL) -> Path | None:
    if url.database in (None, "", ":memory:"):
        return None
    return Path(url.database)


def sqlite_path(engine: Engine) -> Path | None:
    """The file behind a SQLite engine, or None for other databases."""
    if engine.url.get_backend_name() != "sqlite":
        return None
    return _file_of(engine.url)


def _url_of(where: Engine | URL | str) -> URL:
    return where.url if isinstance(where, Engine) else make_url(where)


def describe(where: Engine | URL | str) -> str:
    """What to call the database in a message: the SQLite file, or the URL without its password."""
    url = _url_of(where)
    path = _file_of(url) if url.get_backend_name() == "sqlite" else None
    return str(path) if path is not None else url.render_as_string(hide_password=True)


def explain(error: BaseException, where: Engine | URL | str) -> str:
    """One line naming the database and the cause of a driver error (missing, read-only, locked…)."""
    cause = (str(getattr(error, "orig", None) or error).strip().splitlines() or ["unknown error"])[
        0
    ]
    url = _url_of(where)
    path = _file_of(url) if url.get_backend_name() == "sqlite" else None
    if path is None:
        return f"database {describe(url)}: {cause}"
    return _explain_sqlite(path, cause) + _disk_note(path)


def _explain_sqlite(path: Path, cause: str) -> str:
    lowered = cause.lower()
    if "locked" in lowered or "busy" in lowered:
        return (
            f"database {path} is locked: another program held its write lock for over "
            f"{BUSY_TIMEOUT_S} s; {NOTHING_WRITTEN}"
        )
    if "not a database" in lowered:
        return f"database {path} is not a SQLite database file (or is damaged); {NOTHING_WRITTEN}"
    if "readonly" in lowered or "read-only" in lowered:
        return f"database {path} is read-only ({_why_read_only(path)}); {NOTHING_WRITTEN}"
    if "unable to open" in lowered:
        return f"database {path} cannot be opened: {_why_unopenable(path)}"
    return f"database {path}: {cause}"


def _disk_note(path: Path) -> str:
    """' (the filesystem holding FOLDER is full: N bytes free)' where (nearly) nothing is
    free, else '': the cause of many a failure that SQLite reports otherwise."""
    folder = path.parent if path.parent.is_dir() else None
    if folder is None:
        return ""
    try:
        stat = os.statvfs(folder)
    except OSError:
        return ""
    free = stat.f_bavail * stat.f_frsize
    if free >= NEARLY_FULL_BYTES:
        return ""
    return f" (the filesystem holding {folder} is full: {free} bytes free)"


def _why_read_only(path: Path) -> str:
    if not _writable(path):
        return "the file is not writable"
    if not _writable(path.parent):
        return (
            f"its folder {path.parent} is not writable, and SQLite writes -wal and -shm files there"
        )
    return "opened read-only"


def _why_unopenable(path: Path) -> str:
    if not path.parent.is_dir():
        return (
            f"its folder {path.parent} does not exist; run `hcsf db upgrade` to create the database"
        )
    if not path.exists():
        return "the file does not exist; run `hcsf db upgrade` to create it"
    if path.is_dir():
        return "it is a folder, not a file"
    if not os.access(path, os.R_OK):
        return "the file is not readable"
    if not os.access(path.parent, os.X_OK):
        return f"its folder {path.parent} cannot be entered"
    return "the file or its -wal/-shm files cannot be opened"


@contextmanager
def database_errors(engine: Engine) -> Iterator[None]:
    """Turn driver errors (other than refused rows) into one-line DatabaseErrors naming the cause."""
    try:
        yield
    except sa_exc.IntegrityError:
        raise
    except (sa_exc.OperationalError, sa_exc.DatabaseError, sqlite3.Error) as err:
        raise DatabaseError(explain(err, engine)) from err


@contextmanager
def transaction(engine: Engine) -> Iterator[Session]:
    """One ORM session in one transaction: committed on success, rolled back on any error."""
    with database_errors(engine), _factories(engine)[0]() as session, session.begin():
        yield session


@contextmanager
def spare_room(engine: Engine, pages: int = SPARE_PAGES) -> Iterator[Session]:
    """`transaction`, on a SQLite connection whose page limit is raised by `pages` for it.

    For a write that must succeed even where the database reached `PRAGMA max_page_count`
    (closing a session run after its writer failed); the limit is put back afterwards (SQLite
    keeps it at no less than the pages then in use). On PostgreSQL it is `transaction`.
    """
    if engine.dialect.name != "sqlite":
        with transaction(engine) as session:
            yield session
        return
    with database_errors(engine), engine.connect() as conn:
        raw = conn.connection.driver_connection
        limit = int(raw.execute("PRAGMA max_page_count").fetchone()[0])
        raw.execute(f"PRAGMA max_page_count={min(limit + int(pages), MAX_PAGE_COUNT)}")
        try:
            with Session(bind=conn, expire_on_commit=False) as session, session.begin():
                yield session
        finally:
            raw.execute(f"PRAGMA max_page_count={limit}")


@contextmanager
def read_only(engine: Engine) -> Iterator[Session]:
    """One ORM session on a consistent snapshot that never blocks writers (SQLite: BEGIN DEFERRED)."""
    with database_errors(engine), _factories(engine)[1]() as session, session.begin():
        yield session


def _factories(engine: Engine) -> tuple[sessionmaker[Session], sessionmaker[Session]]:
    """The engine's two session factories (read-write, snapshot), made on first use.

    Made once per engine, not per transaction: each sessionmaker is a new Session class, and
    the first session of a class sets up its event dispatch, most of a millisecond that every
    tablet tap paid twice.
    """
    made = getattr(engine, "_hcsf_session_factories", None)
    if made is None:
        made = (
            sessionmaker(engine, expire_on_commit=False),
            sessionmaker(snapshot(engine), expire_on_commit=False),
        )
        engine._hcsf_session_factories = made  # type: ignore[attr-defined]
    return made


def snapshot(engine: Engine) -> Engine:
    """The engine whose transactions read a snapshot without taking SQLite's write lock."""
    return engine.execution_options(hcsf_begin="DEFERRED")

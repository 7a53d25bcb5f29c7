"""Who is driving a session run: an operating-system lock held by the runner for as long as it runs.

A runner holds its run's lock from the moment the run is opened until it is closed; the
operating system (for SQLite, an ``flock`` on a file beside the database) or the server (for
PostgreSQL, a session-level advisory lock on a connection of its own) drops it the instant
the process dies, whatever killed it. So a run still ``running`` in the database whose lock
can be taken has no runner any more: ``sweep_orphans`` marks it ``interrupted``, keeping its
steps, the next time a session is started and, while ``hcsf serve`` runs, every few seconds
(``hcsf.web.live.LiveHost.watch_orphans``). No heartbeat, no pid that could be reused, and nothing to
clean up after a crash.

On SQLite the lock file also holds the run's closing reserve (``RESERVE_BYTES`` allocated on
the database's filesystem when the run opens): if the disk fills while the run records, the
runner frees it (``free_reserve``) so that closing the run (a few pages, and the checkpoint
that may follow) still finds room. A sweep frees a dead runner's reserve the same way.
"""

from __future__ import annotations

import fcntl
import os
from contextlib import suppress
from pathlib import Path

from sqlalchemy import Connection, Engine, func, select, text

from hcsf.store.db import DatabaseError, describe, sqlite_path, transaction
from hcsf.store.session_models import SessionRun, Step
from hcsf.store.sessions import finish_session

_PG_KEY = 0x4843_5346 & 0x7FFF_FFFF  # "HCSF": the first half of every advisory lock's key
RESERVE_BYTES = 8 * 1024 * 1024
"""The closing reserve of a running run on SQLite: room for the closing transaction's WAL
frames and for the checkpoint that may follow it (the WAL holds up to about 4 MiB of pages
before SQLite checkpoints them into the database file, which may then grow by as much)."""
_HEADER = 64
"""The lock file's first bytes: the owner's pid; the reserve lies after them."""


class RunLock:
    """The lock of one session run; ``acquire`` returns False when another process holds it."""

    def __init__(self, engine: Engine, run_id: int) -> None:
        self.engine = engine
        self.run_id = int(run_id)
        self._fd: int | None = None
        self._conn: Connection | None = None
        db = sqlite_path(engine)
        self.path = None if db is None else db.with_name(f"{db.name}.run-{self.run_id}.lock")

    @property
    def held(self) -> bool:
        return self._fd is not None or self._conn is not None

    def acquire(self) -> bool:
        """Take the lock without waiting; True when this process now holds it."""
        if self.held:
            return True
        if self.engine.dialect.name == "postgresql":
            conn = self.engine.connect()
            got = conn.execute(
                text("SELECT pg_try_advisory_lock(:k, :r)"), {"k": _PG_KEY, "r": self.run_id}
            ).scalar()
            conn.commit()
            if got:
                self._conn = conn
            else:
                conn.close()
            return bool(got)
        if self.path is None:  # an in-memory database: no other process can see its runs
            self._fd = -1
            return True
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise self._error("cannot be opened", exc) from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        with suppress(OSError):  # the pid is for a person reading it; a full disk locks the same
            os.pwrite(fd, f"{os.getpid()}\n".encode().ljust(_HEADER), 0)
        self._fd = fd
        return True

    def keep(self) -> bool:
        """Whether this process still holds the lock of its running run (the session writer
        asks after each batch).

        On PostgreSQL the lock lives as long as its connection: one that died (a restarted
        server) took the lock with it, and a sweep could then take the live run for a dead
        one. The lock is taken again at once on a new connection; False when another process
        took it meanwhile or the run is no longer ``running``. An unreachable server raises.
        """
        if self.engine.dialect.name != "postgresql":
            return self.held
        conn = self._conn
        if conn is not None:
            try:
                conn.execute(text("SELECT 1"))
                conn.commit()
                return True
            except Exception:  # the connection (and with it the lock) is gone
                with suppress(Exception):
                    conn.close()
                self._conn = None
        if not self.acquire():
            return False
        with transaction(self.engine) as s:
            status = s.scalar(select(SessionRun.status).where(SessionRun.id == self.run_id))
        if status != "running":
            self.release()
            return False
        return True

    def reserve(self, nbytes: int = RESERVE_BYTES) -> None:
        """Allocate the closing reserve in the held lock file (SQLite; nothing elsewhere); a disk
        without that much room refuses the run before it starts, naming the file."""
        if self._fd is None or self._fd < 0:
            return
        try:
            os.posix_fallocate(self._fd, _HEADER, nbytes)
        except OSError as exc:
            free = _free_bytes(self.path.parent)
            raise DatabaseError(
                f"cannot start a session on database {describe(self.engine)}: its disk has "
                f"{free // 1024} KiB free, less than the {nbytes // 1024} KiB a run keeps in "
                f"reserve to close itself ({self.path}: {exc.strerror}); free some space first"
            ) from exc

    def free_reserve(self) -> bool:
        """Give the closing reserve back to the filesystem (before closing on a full disk);
        True when there was one to free."""
        if self._fd is None or self._fd < 0:
            return False
        try:
            if os.fstat(self._fd).st_size <= _HEADER:
                return False
            os.ftruncate(self._fd, _HEADER)
        except OSError:
            return False
        return True

    def _error(self, what: str, exc: OSError) -> DatabaseError:
        return DatabaseError(
            f"database {describe(self.engine)}: its run lock {self.path} {what}: "
            f"{exc.strerror or exc}"
        )

    def release(self, *, remove: bool = False) -> None:
        """Let the lock go; ``remove`` deletes a SQLite lock file of a run that is closed."""
        if self._conn is not None:
            conn, self._conn = self._conn, None
            try:
                conn.execute(
                    text("SELECT pg_advisory_unlock(:k, :r)"), {"k": _PG_KEY, "r": self.run_id}
                )
                conn.commit()
            except Exception:  # the connection died (a lost server): so did its lock
                pass
            finally:
                conn.close()
        if self._fd is not None:
            if self._fd >= 0:
                if remove and self.path is not None:
                    Path(self.path).unlink(missing_ok=True)
                os.close(self._fd)
            self._fd = None


def driven_seconds(session, run_id: int, control_hz: float) -> float:
    """The driven time of a run from its recorded steps: (last step + 1) / rate, 0 without any."""
    last = session.scalar(select(func.max(Step.step)).where(Step.session_run_id == run_id))
    return 0.0 if last is None else (int(last) + 1) / control_hz


def is_orphan(engine: Engine, run_id: int) -> bool:
    """Whether run ``run_id`` (status ``running``) has no live runner holding its lock.

    Writes nothing (for listings on a full disk or a read-only folder): a SQLite lock file
    that is missing has no holder; an existing one is tried through a read-only descriptor.
    """
    lock = RunLock(engine, run_id)
    if lock.path is None:
        got = lock.acquire()
        if got:
            lock.release()
        return got
    try:
        fd = os.open(lock.path, os.O_RDONLY)
    except FileNotFoundError:
        return True
    except OSError as exc:
        raise lock._error("cannot be read", exc) from exc
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    finally:
        os.close(fd)
    return True


def _free_bytes(folder: Path) -> int:
    try:
        stat = os.statvfs(folder)
    except OSError:
        return 0
    return stat.f_bavail * stat.f_frsize


ORPHAN_REASON = "its runner's process ended without closing it (its run lock was free)"


def sweep_orphans(engine: Engine, study_id: str, actor: str, control_hz: float) -> list[int]:
    """Mark every ``running`` run of the study whose runner is gone as ``interrupted``.

    Its steps are kept; its driven time is that of its last recorded step; the audit row
    ``session_stop`` says why (``ORPHAN_REASON``). Returns the run ids marked. A run whose
    runner is alive (its lock is held) is left alone. A dead runner's closing reserve is
    freed first, so that a full disk does not keep its run open.
    """
    with transaction(engine) as s:
        running = s.scalars(
            select(SessionRun.id).where(
                SessionRun.study_id == study_id, SessionRun.status == "running"
            )
        ).all()
    marked = []
    for run_id in running:
        lock = RunLock(engine, run_id)
        if not lock.acquire():
            continue
        try:
            lock.free_reserve()
            with transaction(engine) as s:
                run = s.get(SessionRun, run_id)
                if run is None or run.status != "running":  # closed meanwhile by its runner
                    continue
                finish_session(s, run_id, "interrupted", driven_seconds(s, run_id, control_hz),
                               actor, reason=ORPHAN_REASON)  # fmt: skip
                marked.append(run_id)
        finally:
            lock.release(remove=True)
    return marked

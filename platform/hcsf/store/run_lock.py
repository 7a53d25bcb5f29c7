"""Who is driving a session run: an operating-system lock held by the runner for as long as it runs.

A runner holds its run's lock from the moment the run is opened until it is closed; the
operating system (for SQLite, an ``flock`` on a file beside the database) or the server (for
PostgreSQL, a session-level advisory lock on a connection of its own) drops it the instant
the process dies, whatever killed it. So a run still ``running`` in the database whose lock
can be taken has no runner any more: ``sweep_orphans`` marks it ``interrupted``, keeping its
steps, the next time a session is started. No heartbeat, no pid that could be reused, and
nothing to clean up after a crash.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from sqlalchemy import Connection, Engine, func, select, text

from hcsf.store.db import sqlite_path, transaction
from hcsf.store.models import SessionRun, Step
from hcsf.store.sessions import finish_session

_PG_KEY = 0x4843_5346 & 0x7FFF_FFFF  # "HCSF": the first half of every advisory lock's key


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
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return True

    def release(self, *, remove: bool = False) -> None:
        """Let the lock go; ``remove`` deletes a SQLite lock file of a run that is closed."""
        if self._conn is not None:
            self._conn.execute(
                text("SELECT pg_advisory_unlock(:k, :r)"), {"k": _PG_KEY, "r": self.run_id}
            )
            self._conn.commit()
            self._conn.close()
            self._conn = None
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
    """Whether run ``run_id`` (status ``running``) has no live runner holding its lock."""
    lock = RunLock(engine, run_id)
    if not lock.acquire():
        return False
    lock.release()
    return True


def sweep_orphans(engine: Engine, study_id: str, actor: str, control_hz: float) -> list[int]:
    """Mark every ``running`` run of the study whose runner is gone as ``interrupted``.

    Its steps are kept; its driven time is that of its last recorded step. Returns the run
    ids marked. A run whose runner is alive (its lock is held) is left alone.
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
            with transaction(engine) as s:
                run = s.get(SessionRun, run_id)
                if run is None or run.status != "running":  # closed meanwhile by its runner
                    continue
                finish_session(s, run_id, "interrupted", driven_seconds(s, run_id, control_hz),
                               actor)  # fmt: skip
                marked.append(run_id)
        finally:
            lock.release(remove=True)
    return marked

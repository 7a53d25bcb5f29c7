"""The session's one background writer: step rows and events reach the store off the loop's thread.

The 30 Hz loop hands each finished row to ``SessionWriter.step``, which passes them on in
small chunks (every ``handover_s`` = 0.1 s, or 64 rows: one queue put per chunk, so a
simulated session does not wake the thread for every row); a thread feeds them to the store's ``StepWriter`` (one transaction per batch, at most
``max_age_s`` old) and writes the session's events after each batch, so a database that
takes tens of milliseconds to commit never delays a tick. A row is queued only when it is
complete, so no tick writes a half row; a process killed at any moment loses at most the
rows and events of the last batch (about a second).
"""

from __future__ import annotations

import queue
import sqlite3
import threading
import time
from collections.abc import Mapping

from sqlalchemy import Engine
from sqlalchemy import exc as sa_exc

from hcsf.errors import HcsfError
from hcsf.store.db import explain, transaction
from hcsf.store.run_lock import RunLock
from hcsf.store.sessions import record_events
from hcsf.store.steps import StepWriter

_STOP = object()


class WriterError(HcsfError):
    """The background writer could not store a batch; the session cannot go on recording."""


class SessionWriter:
    """Steps and events of one session run, written by a thread of their own.

    Batches are at most ``max_age_s`` (0.5 s) old, half the store's limit, so that a batch's
    own commit time still fits in the second a crash may lose. Use as a context manager (or
    call ``close``): closing writes everything still queued.
    ``error`` holds the first failure of the thread; ``step`` then raises it, so the loop
    stops instead of driving on without recording. With the run's ``lock``, the thread checks
    after each batch that it still holds it (``RunLock.keep``: PostgreSQL's lock dies with a
    lost connection and is taken again); a lock lost to another process is a failure too.
    """

    def __init__(
        self,
        engine: Engine,
        run_id: int,
        *,
        batch_rows: int = 1024,
        max_age_s: float = 0.5,
        handover_s: float = 0.1,
        handover_rows: int = 64,
        lock: RunLock | None = None,
    ) -> None:
        self.engine = engine
        self.run_id = run_id
        self.lock = lock
        self.max_age_s = max_age_s
        self.handover_s, self.handover_rows = handover_s, handover_rows
        self._chunk: list[Mapping[str, object]] = []
        self._chunk_at = time.monotonic()
        self._writer = StepWriter(engine, run_id, batch_rows=batch_rows, max_age_s=max_age_s)
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._events: list[tuple[float, str, float | None]] = []
        self.events_written = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=f"hcsf-writer-{run_id}", daemon=True)
        self._thread.start()

    @property
    def rows_written(self) -> int:
        return self._writer.rows_written

    def step(self, row: Mapping[str, object]) -> None:
        """Queue one complete step row."""
        if self.error is not None:
            raise WriterError(self.failure) from self.error
        chunk = self._chunk
        chunk.append(row)
        if len(chunk) >= self.handover_rows or time.monotonic() - self._chunk_at >= self.handover_s:
            self.hand_over()

    def hand_over(self) -> None:
        """Pass the rows kept since the last hand-over to the thread (the loop calls it on pause)."""
        if self._chunk:
            self._queue.put(self._chunk)
            self._chunk = []
        self._chunk_at = time.monotonic()

    def event(self, t: float, kind: str, value: float | None = None) -> None:
        """Queue one event (written after the steps queued before it)."""
        self.hand_over()
        self._queue.put((float(t), kind, value))

    def close(self) -> None:
        """Write everything queued and stop the thread; raises the thread's failure, if any."""
        self.hand_over()
        if self._thread.is_alive():
            self._queue.put(_STOP)
            self._thread.join()
        if self.error is not None:
            raise WriterError(self.failure) from self.error

    @property
    def failure(self) -> str:
        """The thread's failure in one line naming the database (``''`` while it has none)."""
        error = self.error
        if error is None:
            return ""
        if isinstance(error, HcsfError):
            cause = str(error)
        elif isinstance(error, sqlite3.Error | sa_exc.DBAPIError) or type(
            error
        ).__module__.startswith("psycopg"):
            cause = explain(error, self.engine)
        else:
            cause = f"{type(error).__name__}: {error}"
        return f"recording failed: {cause}"

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the thread ---------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            while True:
                try:
                    item = self._queue.get(timeout=self.max_age_s)
                except queue.Empty:  # nothing new (a pause): write what has waited long enough
                    self._flush()
                    continue
                if item is _STOP:
                    self._flush()
                    return
                if isinstance(item, tuple):
                    self._events.append(item)
                    continue
                before = self._writer.rows_written
                self._writer.extend(item)
                if self._writer.rows_written != before:
                    self._write_events()
                    self._keep_lock()
        except BaseException as exc:  # handed to the loop, which stops
            self.error = exc

    def _flush(self) -> None:
        self._writer.flush()
        self._write_events()
        self._keep_lock()

    def _keep_lock(self) -> None:
        """After a batch: the run's lock still held (taken again after a lost connection)."""
        if self.lock is not None and not self.lock.keep():
            raise WriterError(
                f"session run {self.run_id} lost its run lock to another process while its "
                "database connection was down (a sweep took it for a dead run)"
            )

    def _write_events(self) -> None:
        if not self._events:
            return
        with transaction(self.engine) as s:
            record_events(s, self.run_id, self._events)
        self.events_written += len(self._events)
        self._events = []

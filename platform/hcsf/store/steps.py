"""The batch writer for trajectory steps: one writer per session run, one transaction per batch."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from operator import itemgetter

from sqlalchemy import Engine

from hcsf.errors import HcsfError
from hcsf.store.step_columns import NAMES, NULLABLE, REQUIRED

VALUE_COLUMNS = NAMES
"""The columns a caller supplies (``hcsf.store.step_columns``); the writer adds session_run_id."""
_ORDER = REQUIRED + NULLABLE
"""Insert order: required columns first, so one sum over a slice checks them all (the
required columns are all numbers or booleans; only nullable ones may be text)."""


def _insert_sql(session_run_id: int) -> str:
    return (
        f"INSERT INTO step (session_run_id, {', '.join(_ORDER)}) "
        f"VALUES ({int(session_run_id)}, {', '.join('?' for _ in _ORDER)})"
    )


_COPY = f"COPY step ({', '.join(('session_run_id', *_ORDER))}) FROM STDIN"


class StepWriteError(HcsfError):
    """A step row is malformed; it is refused before it reaches the buffer."""


class StepWriter:
    """Buffers step rows of one session run and writes them in batches.

    A batch is written when it holds `batch_rows` rows or its oldest row is
    `max_age_s` old (so a crash loses at most about a second), and on `flush`
    and `close`. Use as a context manager so the last batch is never lost.
    """

    def __init__(
        self,
        engine: Engine,
        session_run_id: int,
        *,
        batch_rows: int = 1024,
        max_age_s: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.engine = engine
        self.session_run_id = session_run_id
        self.batch_rows = batch_rows
        self.max_age_s = max_age_s
        self.clock = clock
        self.rows_written = 0
        self._buffer: list[tuple] = []
        self._oldest: float | None = None
        self._getter = itemgetter(*_ORDER)
        self._required = len(REQUIRED)
        self._insert = _insert_sql(session_run_id)
        self._postgres = engine.dialect.name == "postgresql"

    def append(self, step: Mapping[str, object]) -> None:
        """Add one step (a mapping of every VALUE_COLUMNS entry, Python numbers); a malformed one is refused."""
        try:
            values = self._getter(step)
            total = sum(values[: self._required])
        except KeyError as e:
            raise StepWriteError(f"step row lacks column {e.args[0]!r}") from None
        except TypeError:
            total = math.nan
        if not math.isfinite(total):  # a NaN, an infinity or a non-number in a required column
            raise StepWriteError(_describe_bad(step))
        self._buffer.append(values)
        if self._oldest is None:
            self._oldest = self.clock()
        if len(self._buffer) >= self.batch_rows or self.clock() - self._oldest >= self.max_age_s:
            self.flush()

    def extend(self, steps: Iterable[Mapping[str, object]]) -> None:
        for step in steps:
            self.append(step)

    def flush(self) -> None:
        """Write the buffered rows in one transaction; on failure they stay buffered."""
        if not self._buffer:
            return
        batch = self._buffer
        with self.engine.begin() as conn:
            if self._postgres:
                with conn.connection.driver_connection.cursor() as cur, cur.copy(_COPY) as copy:
                    for row in batch:
                        copy.write_row((self.session_run_id, *row))
            else:
                conn.connection.driver_connection.executemany(self._insert, batch)
        self.rows_written += len(batch)
        self._buffer = []
        self._oldest = None

    def close(self) -> None:
        self.flush()

    def __enter__(self) -> StepWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _describe_bad(step: Mapping[str, object]) -> str:
    for name in REQUIRED:
        value = step[name]
        if not isinstance(value, int | float) or not math.isfinite(value):
            return (
                f"step {step.get('step')!r}: column {name!r} must be a finite number, got {value!r}"
            )
    return f"step {step.get('step')!r}: the required columns do not sum to a finite number"

"""Replaying a recorded run: its header (run, events) and its steps in windows, for the replay page
(``/sessions/{run_id}/replay``), its API (``/api/v1/sessions/{run_id}``) and the self-contained
file of ``hcsf session replay RUN_ID --html FILE``.

Example::

    header = replay_header(engine, protocol, 7)            # RunNotFound: not in this study
    window = replay_window(engine, protocol, 7, 0, 1800)   # {"step": [...], "t": [...], ...}
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from sqlalchemy import Engine

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol
from hcsf.store.db import read_only
from hcsf.store.replay import (
    WINDOW_COLUMNS,
    RunNotFound,
    check_run,
    find_run,
    run_events,
    step_window,
)

__all__ = ["RunNotFound", "WindowError", "replay_bundle", "replay_header", "replay_window"]

WINDOW_MAX = 5000
"""The most steps one window may ask for (about 2¾ minutes at 30 Hz)."""
WINDOW_DEFAULT = 1800
"""The steps a window holds when ``to`` is not given (a minute at 30 Hz)."""


class WindowError(HcsfError):
    """A window of steps that cannot be asked for (the API answers 400)."""


def replay_header(engine: Engine, protocol: Protocol, run_id: int) -> dict[str, Any]:
    """The run (code, session, condition and its label, status, steps recorded so far), its
    events and the window rules, as plain JSON values."""
    with read_only(engine) as s:
        run = find_run(s, protocol.study.id, run_id)
        events = run_events(s, run_id)
    labels = {c.code: c.label for c in protocol.conditions}
    meta = asdict(run) | {
        "started_at": run.started_at.isoformat(),
        "label": labels.get(run.condition, run.condition),
        "control_rate_hz": protocol.study.control_rate_hz,
    }
    return {"run": meta, "events": [asdict(e) for e in events], "columns": list(WINDOW_COLUMNS),
            "window_max": WINDOW_MAX}  # fmt: skip


def check_window(start: int, stop: int | None) -> tuple[int, int]:
    """``(from, to)`` with ``to`` defaulted; WindowError naming the problem."""
    stop = start + WINDOW_DEFAULT if stop is None else stop
    if start < 0:
        raise WindowError(f"from={start} must be 0 or more (the first step is 0)")
    if stop < start:
        raise WindowError(f"to={stop} is before from={start}: a window runs from ≤ to")
    if stop - start > WINDOW_MAX:
        raise WindowError(
            f"a window holds at most {WINDOW_MAX} steps; from={start} to={stop} asks for "
            f"{stop - start}: ask for it in smaller windows"
        )
    return start, stop


def replay_window(
    engine: Engine, protocol: Protocol, run_id: int, start: int, stop: int | None = None
) -> dict[str, Any]:
    """Steps ``start`` ≤ step < ``stop`` of the run as columns; empty beyond its recorded steps
    (a run still running gives what is recorded so far)."""
    start, stop = check_window(start, stop)
    with read_only(engine) as s:
        check_run(s, protocol.study.id, run_id)
        columns = step_window(s, run_id, start, stop)
    return {"run_id": run_id, "from": start, "to": stop, "count": len(columns["step"]),
            "columns": columns}  # fmt: skip


def replay_bundle(engine: Engine, protocol: Protocol, run_ids: list[int]) -> list[dict[str, Any]]:
    """Each run's header with every recorded step in one window (for a self-contained file)."""
    out = []
    for run_id in run_ids:
        header = replay_header(engine, protocol, run_id)
        with read_only(engine) as s:
            header["columns_data"] = step_window(s, run_id, 0, 2**31 - 1)
        out.append(header)
    return out

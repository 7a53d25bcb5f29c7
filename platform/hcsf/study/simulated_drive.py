"""Simulated sessions: drivers steer ego cars of the embedded simulator through safety filters.

One `drive` runs several cars at once in one batched core (one filter per car, one shared
driver object for all of them) for a fixed time, and records every control tick and every
incident in the export format's columns (docs/data-format.md), each tick's row made by the
recorder (``hcsf.study.recorder.step_row``) a session uses, so that the analysis package's
metric definitions apply unchanged. Driver inputs are absolute wheel and pedal
positions; the filter sees and returns action increments (``hcsf.sim.controls``), and the
recorded ``human_*`` and applied inputs are those increments.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from hcsf.safety.filters import SafetyFilter
from hcsf.sim.controls import increment_from_absolute
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.drivers import Driver
from hcsf.sim.track import Track
from hcsf.store.step_columns import NAMES, column
from hcsf.study.recorder import Tick, step_row
from hcsf.study.runtime import configure_process

#: The per-tick values a session stores (the step table's columns after ``step`` and ``t``).
STEP_COLUMNS = tuple(c for c in NAMES if c not in ("step", "t"))


@dataclass
class DriveRecord:
    """What one `drive` recorded: steps and events of every car, keyed by ``participant``."""

    steps: pd.DataFrame
    events: pd.DataFrame
    seconds: float


_DTYPES = {"float": np.float64, "int": np.float64, "bool": object, "str": object}
"""Recording arrays by column type: ints as floats (a missing one is NaN), the rest as objects."""


def _tick(info: dict, i: int, t: int, control_hz: float, n_opponents: int) -> Tick:
    """Car ``i``'s values after tick ``t`` from the core's ``info``."""
    return Tick(
        step=t,
        t=t / control_hz,
        margin=info["margin"][i],
        x=info["x"][i],
        y=info["y"][i],
        z=info["z"][i],
        speed=info["speed"][i],
        opponent_distance=info["opponent_distance"][i] if n_opponents else None,
        lap=info["lap"][i],
    )


def drive(
    track: Track,
    driver: Driver,
    filters: Sequence[SafetyFilter],
    participants: Sequence[str],
    seconds: float,
    *,
    session: int = 2,
    seed: int = 0,
    n_opponents: int = 1,
    control_hz: float = 30.0,
    opponent_gap: float | Sequence[float] | None = None,
) -> DriveRecord:
    """Drive ``len(filters)`` cars for ``seconds``: car i through ``filters[i]``.

    ``driver`` must drive as many cars as there are filters. A failure (margin < 0) is
    recorded as a ``collision`` when the ego touched an opponent, else ``out_of_track``,
    followed by a ``reset`` at the closest point of the reference path; a car stationary
    for too long is reset too. Completed laps are ``lap`` events with their time.
    ``opponent_gap`` (m, one value or one per car) starts the cars' opponents that far ahead
    instead of a gap drawn per car, so that cars differing only in their filter start from
    the same scene.
    """
    configure_process()
    n = len(filters)
    if n == 0 or len(participants) != n:
        raise ValueError("one participant code per filter, at least one")
    ticks = round(seconds * control_hz)
    if ticks < 1:
        raise ValueError(f"seconds must give at least one tick, got {seconds}")
    config = CoreConfig(n_opponents=n_opponents, control_hz=control_hz, max_episode_steps=None)
    core = BatchedRaceCore(track, n, config, seed=seed)
    obs = core.reset(seed=seed, opponent_gap=opponent_gap)
    driver.reset()
    rec = {c: np.empty((ticks, n), dtype=_DTYPES[column(c).type]) for c in STEP_COLUMNS}
    events: list[tuple[str, float, str, float]] = []
    applied = np.empty((n, 3))
    for t in range(ticks):
        u_human = increment_from_absolute(driver.act(core.view()), core.controls[:n], control_hz)
        decisions = [f.decide_or_fallback(obs[i], u_human[i]) for i, f in enumerate(filters)]
        for i, d in enumerate(decisions):
            applied[i] = d.u
        obs, _, terminated, _, info = core.step(applied)
        ticked = [
            step_row(d, _tick(info, i, t, control_hz, n_opponents)) for i, d in enumerate(decisions)
        ]
        for name in STEP_COLUMNS:
            rec[name][t] = [row[name] for row in ticked]
        t_next = (t + 1) / control_hz
        for i in np.flatnonzero(info["lap_completed"]):
            events.append((participants[i], t_next, "lap", float(info["last_lap_time"][i])))
        for i in np.flatnonzero(terminated):
            if info["failure"][i]:
                kind = "collision" if info["collision"][i] else "out_of_track"
                events.append((participants[i], t_next, kind, np.nan))
            events.append((participants[i], t_next, "reset", np.nan))
        if terminated.any():
            rows = np.flatnonzero(terminated)
            core.reset_envs(rows)
            driver.reset(rows)
            obs = core.observe()
    return DriveRecord(
        _steps_frame(rec, participants, session, control_hz),
        _events_frame(events, session),
        ticks / control_hz,
    )


def _steps_frame(
    rec: dict[str, np.ndarray], participants: Sequence[str], session: int, control_hz: float
) -> pd.DataFrame:
    """Ticks × cars arrays as export-format rows, car by car."""
    ticks, n = rec["x"].shape
    step = np.tile(np.arange(ticks), n)
    frame = pd.DataFrame(
        {
            "participant": np.repeat(np.asarray(participants, dtype=object), ticks),
            "session": np.full(ticks * n, session, dtype=np.int64),
            "step": step,
            "t": step / control_hz,
        }
    )
    for name in STEP_COLUMNS:
        values = rec[name].T.ravel()
        c = column(name)
        if c.type == "int":
            values = pd.array(values, dtype="Int64") if c.nullable else values.astype(np.int64)
        elif c.type == "bool":
            values = pd.array(values, dtype="boolean") if c.nullable else values.astype(bool)
        frame[name] = values
    return frame


def _events_frame(events: list[tuple[str, float, str, float]], session: int) -> pd.DataFrame:
    frame = pd.DataFrame(events, columns=["participant", "t", "kind", "value"])
    frame.insert(1, "session", np.full(len(frame), session, dtype=np.int64))
    return frame.astype({"participant": object, "t": float, "kind": object, "value": float})

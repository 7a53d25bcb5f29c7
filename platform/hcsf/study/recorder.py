"""Decision + tick → step row: the one mapping from a filter's decision to a recorded step.

The row holds every column of ``hcsf.store.step_columns`` as plain Python values (float,
int, bool, str or None), ready for the store's batch writer (``hcsf.store.steps``) or a
data frame. Every simulated or live session records its ticks through :func:`step_row`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from hcsf.safety.filters import Decision


class Tick(NamedTuple):
    """What one control tick observed after the decision was applied, for its step row.

    ``step`` counts ticks from 0 and ``t`` is seconds since the session's start; ``margin``
    (m) is g(x), ``x, y, z`` (m) the ego position, ``speed`` in m/s, ``opponent_distance``
    (m) the signed gap to the nearest opponent (negative in contact) or None without one,
    ``lap`` the lap counter (``hcsf.store.step_columns`` says each column's bounds).
    """

    step: int
    t: float
    margin: float
    x: float
    y: float
    z: float
    speed: float
    opponent_distance: float | None
    lap: int


def _optional(value: float | None) -> float | None:
    """A float, or None for a value that is missing or not finite (stored as NULL)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _human_channel(value: float, applied: float) -> float:
    """The driver's input on one channel as recorded: clipped to [-1, 1]; the applied value
    where the input was not a number at all (the decision's ``fault`` says so)."""
    if not math.isfinite(value):
        return applied
    return min(max(value, -1.0), 1.0)


def step_row(decision: Decision, tick: Tick) -> dict[str, object]:
    """The step row of one tick: the decision's fields and the tick's observed values.

    The driver's input is recorded as the filter received it; a refused input (the safe
    path, ``fault`` set) that held a non-finite value or lay outside [-1, 1] is recorded
    with those channels as the applied value or clipped, so that the row is always
    storable and the export always valid, while ``fault`` keeps what was wrong.
    """
    applied = decision.u.tolist()
    human = decision.u_human.tolist()  # checked by the filter, unless the input was refused
    if decision.fault is not None:
        human = [_human_channel(h, u) for h, u in zip(human, applied, strict=True)]
    return dict(
        step=int(tick.step),
        t=float(tick.t),
        human_steer=human[0],
        human_throttle=human[1],
        human_brake=human[2],
        steer=applied[0],
        throttle=applied[1],
        brake=applied[2],
        intervened=bool(decision.intervened),
        q_human=_optional(decision.q_human),
        v=_optional(decision.v),
        lam=_optional(decision.lam),
        latency_ms=float(decision.latency_s) * 1e3,
        margin=float(tick.margin),
        x=float(tick.x),
        y=float(tick.y),
        z=float(tick.z),
        speed=float(tick.speed),
        opponent_distance=_optional(tick.opponent_distance),
        lap=int(tick.lap),
        candidate_index=None if decision.candidate_index is None else int(decision.candidate_index),
        constraint_met=None if decision.constraint_met is None else bool(decision.constraint_met),
        fault=decision.fault,
    )

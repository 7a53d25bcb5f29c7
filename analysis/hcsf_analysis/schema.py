"""The export format's columns as data: type, range, allowed values, required or not.

One place that says what `load.py` checks; it mirrors docs/data-format.md. A column that is
present must hold its type, within its bounds and choices, and be empty only where
``nullable``; one that is not ``required`` may be left out, and then reads as empty.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from hcsf_analysis.labels import EVENT_KINDS, LIKERT_METRICS, POLARITIES, SESSION_STATUSES

Kind = Literal["str", "int", "float", "bool"]


@dataclass(frozen=True)
class Column:
    """One column of an export file and what a valid value looks like."""

    name: str
    kind: Kind
    required: bool = True
    nullable: bool = False
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()


def _inputs(prefix: str) -> tuple[Column, ...]:
    return tuple(
        Column(f"{prefix}{c}", "float", lo=-1.0, hi=1.0) for c in ("steer", "throttle", "brake")
    )


PARTICIPANTS: tuple[Column, ...] = (
    Column("participant", "str"),
    Column("group", "str"),
    Column("skill", "int", lo=1, hi=5),
    Column("assigned_at", "str", required=False, nullable=True),
)

# The platform declares the columns of sessions.csv, steps.parquet and events.csv once
# (hcsf.store.export_columns, hcsf.store.step_columns); this package may not import it, so it
# keeps this copy: the same names, order, types, bounds, nullability and allowed values, which
# tests/analysis/test_step_schema.py holds equal to the platform's. `required` is the
# analysis's own: a column an export from another rig may leave out (read as empty then).
SESSIONS: tuple[Column, ...] = (
    Column("participant", "str"),
    Column("session", "int", lo=1),
    Column("condition", "str"),
    Column("status", "str", choices=SESSION_STATUSES),
    Column("started_at", "str", required=False),
    Column("ended_at", "str", required=False, nullable=True),
    Column("duration_s", "float", nullable=True, lo=0.0),
)

STEPS: tuple[Column, ...] = (
    Column("participant", "str"),
    Column("session", "int", lo=1),
    Column("step", "int", lo=0),
    Column("t", "float", lo=0.0),
    *_inputs("human_"),
    *_inputs(""),
    Column("intervened", "bool"),
    Column("q_human", "float", required=False, nullable=True),
    Column("v", "float", required=False, nullable=True),
    Column("lam", "float", required=False, nullable=True, lo=0.0, hi=1.0),
    Column("latency_ms", "float", required=False, nullable=True, lo=0.0),
    # Signed, in metres: negative off the track or in contact with the opponent (no minimum).
    Column("margin", "float", required=False),
    Column("x", "float"),
    Column("y", "float"),
    Column("z", "float"),
    Column("speed", "float", required=False, lo=0.0),
    # Signed box gap, in metres: negative = overlap (a collision); empty without an opponent.
    Column("opponent_distance", "float", nullable=True),
    Column("lap", "int", required=False, lo=0),
    Column("candidate_index", "int", required=False, nullable=True, lo=0),
    Column("constraint_met", "bool", required=False, nullable=True),
    Column("fault", "str", required=False, nullable=True),
)

EVENTS: tuple[Column, ...] = (
    Column("participant", "str"),
    Column("session", "int", lo=1),
    Column("t", "float", lo=0.0),
    Column("kind", "str", choices=EVENT_KINDS),
    Column("value", "float", nullable=True, lo=0.0),
)

RESPONSES: tuple[Column, ...] = (
    Column("participant", "str"),
    Column("session", "int", lo=1),
    Column("item", "str", required=False, nullable=True),
    Column("metric", "str", choices=LIKERT_METRICS),
    Column("polarity", "str", choices=POLARITIES),
    Column("rating", "int", lo=1, hi=5),
    Column("answered_at", "str", required=False, nullable=True),
)

# Optional extension (not in the platform's export): the γ ablation of the paper's appendix,
# one row per evaluation run of the HCSF with a given γ.
ABLATION: tuple[Column, ...] = (
    Column("gamma", "float", lo=0.0, hi=1.0),
    Column("im_mean", "float", lo=0.0),
    Column("id_mean", "float", lo=0.0),
    Column("jerk_mean", "float", lo=0.0),
)

# The columns that hold condition codes: their allowed values are the study's conditions
# (study.json → protocol.conditions, `hcsf_analysis.conditions`), not a list in this file.
CONDITION_COLUMNS: dict[str, str] = {"participants.csv": "group", "sessions.csv": "condition"}

FILES: dict[str, tuple[Column, ...]] = {
    "participants.csv": PARTICIPANTS,
    "sessions.csv": SESSIONS,
    "steps.parquet": STEPS,
    "events.csv": EVENTS,
    "responses.csv": RESPONSES,
    "ablation.csv": ABLATION,
}

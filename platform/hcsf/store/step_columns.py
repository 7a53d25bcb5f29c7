"""The one declaration of a recorded step: each column's name, type, unit, nullability, meaning.

A step is one 30 Hz control tick. The ORM model (``hcsf.store.models.Step``), the batch
writer (``hcsf.store.steps``), the export (``steps.parquet``), the recorder that turns a
filter decision into a row (``hcsf.study.recorder``) and docs/data-format.md all follow this
tuple; tests check the analysis package's step schema and the docs against it. Migrations
state their columns once, as written when they were made, and never import this module.

The order is the table's and the export's column order: a new column goes at the end (a
migration appends it to existing tables).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

ColumnType = Literal["int", "float", "bool", "str"]


@dataclass(frozen=True)
class StepColumn:
    """One per-tick value: ``nullable`` ones may be missing (NULL, NaN in the export)."""

    name: str
    type: ColumnType
    unit: str
    meaning: str
    nullable: bool = False


def _inputs(prefix: str, whose: str) -> tuple[StepColumn, ...]:
    return tuple(
        StepColumn(f"{prefix}{channel}", "float", "", f"{whose} {channel} increment, in [-1, 1]")
        for channel in ("steer", "throttle", "brake")
    )


STEP_COLUMNS: tuple[StepColumn, ...] = (
    StepColumn("step", "int", "", "tick index from 0"),
    StepColumn("t", "float", "s", "time since the session's start"),
    *_inputs("human_", "the driver's"),
    *_inputs("", "the applied (filtered)"),
    StepColumn("intervened", "bool", "", "the filter changed or replaced the driver's input"),
    StepColumn(
        "q_human", "float", "", "Q(x, u_human); empty where no monitor evaluated it", nullable=True
    ),
    StepColumn(
        "v", "float", "", "V(x) = Q(x, u_fb(x)); empty where no monitor evaluated it", nullable=True
    ),
    StepColumn(
        "lam",
        "float",
        "",
        "the chosen λ in [0, 1] on the segment from u_human (0) to the fallback (1); "
        "LRSF: 0 or 1; unassisted: 0",
        nullable=True,
    ),
    StepColumn("latency_ms", "float", "ms", "the filter's decision time", nullable=True),
    StepColumn(
        "margin",
        "float",
        "m",
        "g(x): min(signed distance to the track edge, to the nearest opponent)",
    ),
    StepColumn("x", "float", "m", "ego position in the world frame"),
    StepColumn("y", "float", "m", "ego position in the world frame"),
    StepColumn("z", "float", "m", "ego position in the world frame"),
    StepColumn("speed", "float", "m/s", "ego speed"),
    StepColumn(
        "opponent_distance",
        "float",
        "m",
        "distance to the nearest opponent; empty without one",
        nullable=True,
    ),
    StepColumn("lap", "int", "", "lap counter"),
    StepColumn(
        "candidate_index",
        "int",
        "",
        "HCSF: index of the chosen candidate on its N-point grid (λ = index / (N − 1)); "
        "empty for other filters and on the safe path",
        nullable=True,
    ),
    StepColumn(
        "constraint_met",
        "bool",
        "",
        "HCSF: the applied candidate satisfies Q ≥ γ·V (false when none did and the "
        "fallback was applied); empty for other filters and on the safe path",
        nullable=True,
    ),
    StepColumn(
        "fault",
        "str",
        "",
        "why the filter refused its input and applied the safe path (non-finite observation "
        "or input, overflowing networks); empty for a normal decision",
        nullable=True,
    ),
)

NAMES: tuple[str, ...] = tuple(c.name for c in STEP_COLUMNS)
NULLABLE: tuple[str, ...] = tuple(c.name for c in STEP_COLUMNS if c.nullable)
REQUIRED: tuple[str, ...] = tuple(c.name for c in STEP_COLUMNS if not c.nullable)
EXPORT_KEYS: tuple[StepColumn, ...] = (
    StepColumn("participant", "str", "", "the participant's code"),
    StepColumn("session", "int", "", "the session number"),
)
"""The columns ``steps.parquet`` puts before the step's own: which run a step belongs to."""


def column(name: str) -> StepColumn:
    """The declared column ``name``; KeyError naming it when there is none."""
    for c in STEP_COLUMNS:
        if c.name == name:
            return c
    raise KeyError(f"no step column {name!r}; declared: {', '.join(NAMES)}")


def markdown_table() -> str:
    """The steps.parquet table of docs/data-format.md, one row per column, keys first."""
    lines = ["| column | type | unit | nullable | meaning |", "|---|---|---|---|---|"]
    for c in (*EXPORT_KEYS, *STEP_COLUMNS):
        nullable = "yes" if c.nullable else ""
        lines.append(f"| {c.name} | {c.type} | {c.unit} | {nullable} | {c.meaning} |")
    return "\n".join(lines) + "\n"

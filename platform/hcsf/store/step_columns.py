"""The one declaration of a recorded step: each column's name, type, unit, bounds, nullability, meaning.

A step is one 30 Hz control tick. The ORM model (``hcsf.store.session_models.Step``), the batch
writer (``hcsf.store.steps``), the export (``steps.parquet``), the recorder that turns a
filter decision into a row (``hcsf.study.recorder``) and docs/data-format.md all follow this
tuple; tests check the analysis package's step schema and the docs against it. Migrations
state their columns once, as written when they were made, and never import this module.
The export's other files are declared beside it, in ``hcsf.store.export_columns``.

Sign conventions: ``margin`` and ``opponent_distance`` are signed gaps in metres, negative
when the car is off the track or overlaps the opponent (``hcsf.sim.core`` reports the
separating-axis gap between the two cars' boxes, minus the penetration depth on contact), so
neither has a lower bound.

The order is the table's and the export's column order: a new column goes at the end (a
migration appends it to existing tables).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

ColumnType = Literal["int", "float", "bool", "str"]


@dataclass(frozen=True)
class Column:
    """One column of an export file: ``nullable`` ones may be empty (NULL, NaN in the export).

    ``lo`` and ``hi`` bound a number where a bound exists (inclusive); ``choices`` lists the
    only values a text column may hold (none: any text).
    """

    name: str
    type: ColumnType
    unit: str
    meaning: str
    nullable: bool = False
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()

    def values(self) -> str:
        """The allowed values in words, for the docs: ``[-1, 1]``, ``≥ 0``, ``a, b``, or ''."""
        if self.choices:
            return ", ".join(f"`{c}`" for c in self.choices)
        if self.lo is not None and self.hi is not None:
            return f"[{self.lo:g}, {self.hi:g}]"
        if self.lo is not None:
            return f"≥ {self.lo:g}"
        if self.hi is not None:
            return f"≤ {self.hi:g}"
        return ""


def _inputs(prefix: str, whose: str) -> tuple[Column, ...]:
    return tuple(
        Column(f"{prefix}{channel}", "float", "", f"{whose} {channel} increment", lo=-1.0, hi=1.0)
        for channel in ("steer", "throttle", "brake")
    )


STEP_COLUMNS: tuple[Column, ...] = (
    Column("step", "int", "", "tick index from 0", lo=0),
    Column("t", "float", "s", "time since the session's start", lo=0.0),
    *_inputs("human_", "the driver's"),
    *_inputs("", "the applied (filtered)"),
    Column("intervened", "bool", "", "the filter changed or replaced the driver's input"),
    Column(
        "q_human", "float", "", "Q(x, u_human); empty where no monitor evaluated it", nullable=True
    ),
    Column(
        "v", "float", "", "V(x) = Q(x, u_fb(x)); empty where no monitor evaluated it", nullable=True
    ),
    Column(
        "lam",
        "float",
        "",
        "the chosen λ on the segment from u_human (0) to the fallback (1); "
        "LRSF: 0 or 1; unassisted: 0",
        nullable=True,
        lo=0.0,
        hi=1.0,
    ),
    Column("latency_ms", "float", "ms", "the filter's decision time", nullable=True, lo=0.0),
    Column(
        "margin",
        "float",
        "m",
        "g(x), signed: min(distance to the track edge, gap to the nearest opponent); "
        "negative when off the track or in contact",
    ),
    Column("x", "float", "m", "ego position in the world frame"),
    Column("y", "float", "m", "ego position in the world frame"),
    Column("z", "float", "m", "ego position in the world frame"),
    Column("speed", "float", "m/s", "ego speed", lo=0.0),
    Column(
        "opponent_distance",
        "float",
        "m",
        "signed gap between the ego's and the nearest opponent's boxes; negative = overlap "
        "(contact, a collision), minus the penetration depth; empty without an opponent",
        nullable=True,
    ),
    Column("lap", "int", "", "lap counter", lo=0),
    Column(
        "candidate_index",
        "int",
        "",
        "HCSF: index of the chosen candidate on its N-point grid (λ = index / (N − 1)); "
        "empty for other filters and on the safe path",
        nullable=True,
        lo=0,
    ),
    Column(
        "constraint_met",
        "bool",
        "",
        "HCSF: the applied candidate satisfies Q ≥ γ·V (false when none did and the "
        "fallback was applied); empty for other filters and on the safe path",
        nullable=True,
    ),
    Column(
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
EXPORT_KEYS: tuple[Column, ...] = (
    Column("participant", "str", "", "the participant's code"),
    Column("session", "int", "", "the session number", lo=1),
)
"""The columns ``steps.parquet`` puts before the step's own: which run a step belongs to."""


def column(name: str) -> Column:
    """The declared column ``name``; KeyError naming it when there is none."""
    for c in STEP_COLUMNS:
        if c.name == name:
            return c
    raise KeyError(f"no step column {name!r}; declared: {', '.join(NAMES)}")


def markdown_table(columns: tuple[Column, ...] = (*EXPORT_KEYS, *STEP_COLUMNS)) -> str:
    """The docs table of ``columns`` (by default steps.parquet's, keys first), one row each."""
    lines = [
        "| column | type | unit | values | nullable | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for c in columns:
        nullable = "yes" if c.nullable else ""
        lines.append(
            f"| {c.name} | {c.type} | {c.unit} | {c.values()} | {nullable} | {c.meaning} |"
        )
    return "\n".join(lines) + "\n"

"""The export's sessions.csv and events.csv declared once, beside steps.parquet's columns.

The export writer (``hcsf.store.export``) writes these columns in this order, the tables of
docs/data-format.md are rendered from them (``render_docs``; re-render with
``python -m hcsf.store.export_columns docs/data-format.md``), and the analysis package keeps
a copy that tests/analysis/test_step_schema.py holds equal to them (names, types, bounds,
nullability, allowed values). The allowed statuses and event kinds are the database's own
(``hcsf.store.models``).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from hcsf.store.base import EVENT_KINDS, SESSION_STATUSES
from hcsf.store.step_columns import EXPORT_KEYS, STEP_COLUMNS, Column, markdown_table

SESSION_COLUMNS: tuple[Column, ...] = (
    Column("participant", "str", "", "the participant's code"),
    Column("session", "int", "", "the session number (the protocol's sessions run 1..n)", lo=1),
    Column(
        "condition",
        "str",
        "",
        "the condition driven in this session: a condition code of `protocol.conditions`",
    ),
    Column(
        "status",
        "str",
        "",
        "how the run ended (`running` if exported mid-session); only `completed` sessions "
        "are analysed",
        choices=SESSION_STATUSES,
    ),
    Column("started_at", "str", "", "when the run was opened (ISO 8601 UTC)"),
    Column("ended_at", "str", "", "when the run was closed; empty while running", nullable=True),
    Column(
        "duration_s",
        "float",
        "s",
        "driven time: the recorded ticks / the control rate (pauses not counted); "
        "empty while running",
        nullable=True,
        lo=0.0,
    ),
)

EVENT_COLUMNS: tuple[Column, ...] = (
    Column("participant", "str", "", "the participant's code"),
    Column("session", "int", "", "the session number", lo=1),
    Column("t", "float", "s", "time since the session's start", lo=0.0),
    Column(
        "kind",
        "str",
        "",
        "a failure (`out_of_track`, `collision`), the `reset` after a failure or a car "
        "standing still, or a completed `lap`",
        choices=EVENT_KINDS,
    ),
    Column(
        "value",
        "float",
        "s",
        "the lap time for `lap` (empty when unknown); empty for the other kinds",
        nullable=True,
        lo=0.0,
    ),
)

FILES: dict[str, tuple[Column, ...]] = {
    "sessions.csv": SESSION_COLUMNS,
    "steps.parquet": (*EXPORT_KEYS, *STEP_COLUMNS),
    "events.csv": EVENT_COLUMNS,
}
"""The declared export files and their columns, in the order they are written."""


def names(file: str) -> tuple[str, ...]:
    """The column names of ``file``, in the order the export writes them."""
    return tuple(c.name for c in FILES[file])


def render_docs(text: str) -> str:
    """``text`` (docs/data-format.md) with the first table under each declared file's heading
    replaced by the rendering of its declaration; ValueError naming a missing section."""
    for file, columns in FILES.items():
        heading = re.search(rf"^## {re.escape(file)}\b.*$", text, re.M)
        if heading is None:
            raise ValueError(f"no '## {file}' section to render its table into")
        following = re.compile(r"^## ", re.M).search(text, heading.end())
        end = following.start() if following else len(text)
        table = re.compile(r"^\|.*\n(?:\|.*\n)*", re.M).search(text, heading.end(), end)
        if table is None:
            raise ValueError(f"the '## {file}' section has no table")
        text = text[: table.start()] + markdown_table(columns) + text[table.end() :]
    return text


def main(argv: list[str]) -> int:
    """Re-render the tables of the data-format page named in ``argv`` (default the repo's)."""
    path = Path(argv[0]) if argv else Path("docs/data-format.md")
    try:
        old = path.read_text(encoding="utf-8")
        new = render_docs(old)
    except (OSError, ValueError) as exc:
        print(f"error: {path}: {exc}", file=sys.stderr)
        return 2
    if new == old:
        print(f"{path}: tables already follow the declaration")
    else:
        path.write_text(new, encoding="utf-8")
        print(f"{path}: re-rendered the {', '.join(FILES)} tables")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

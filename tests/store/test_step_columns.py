"""The export's one declaration: the step table, the writer, the export and the docs follow it."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pytest
from sqlalchemy import Boolean, Float, Integer, Text

from hcsf.store import export_columns, step_columns
from hcsf.store.base import EVENT_KINDS, SESSION_STATUSES
from hcsf.store.export import EVENT_COLUMNS, SESSION_COLUMNS, STEP_SCHEMA
from hcsf.store.session_models import Step
from hcsf.store.step_columns import EXPORT_KEYS, NAMES, STEP_COLUMNS, column, markdown_table
from hcsf.store.steps import REQUIRED, VALUE_COLUMNS

DOC = Path(__file__).resolve().parents[2] / "docs" / "data-format.md"
SQL = {"int": Integer, "float": Float, "bool": Boolean, "str": Text}
ARROW = {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(), "str": pa.string()}


def test_the_docs_tables_are_the_declarations() -> None:
    """docs/data-format.md's sessions, steps and events tables are exactly their rendering;
    on a difference, re-render: ``python -m hcsf.store.export_columns docs/data-format.md``."""
    text = DOC.read_text(encoding="utf-8")
    assert export_columns.render_docs(text) == text
    assert markdown_table() in text


def test_rendering_replaces_a_stale_table_and_names_a_missing_section(tmp_path: Path) -> None:
    text = DOC.read_text(encoding="utf-8")
    stale = text.replace(
        "| opponent_distance | float | m |  | yes |",
        "| opponent_distance | float | m | ≥ 0 | yes |",
    )
    assert stale != text and export_columns.render_docs(stale) == text
    page = tmp_path / "data-format.md"
    page.write_text(stale, encoding="utf-8")
    assert export_columns.main([str(page)]) == 0
    assert page.read_text(encoding="utf-8") == text
    with pytest.raises(ValueError, match=r"no '## events\.csv' section"):
        export_columns.render_docs(text.replace("## events.csv", "## events"))


def test_the_bounds_read_as_the_docs_print_them() -> None:
    assert column("steer").values() == "[-1, 1]"
    assert column("speed").values() == "≥ 0"
    assert column("opponent_distance").values() == ""  # signed: negative on contact
    assert column("margin").values() == ""
    assert export_columns.SESSION_COLUMNS[3].values().startswith("`running`, `completed`")


def test_the_export_writes_the_declared_csv_columns_in_order() -> None:
    assert export_columns.names("sessions.csv") == SESSION_COLUMNS
    assert export_columns.names("events.csv") == EVENT_COLUMNS
    statuses = {c.name: c.choices for c in export_columns.SESSION_COLUMNS}["status"]
    assert statuses == SESSION_STATUSES
    kinds = {c.name: c.choices for c in export_columns.EVENT_COLUMNS}["kind"]
    assert kinds == EVENT_KINDS


def test_every_column_is_declared_once_with_a_type_and_a_meaning() -> None:
    assert len(set(NAMES)) == len(NAMES)
    assert NAMES[:2] == ("step", "t")
    for c in (*EXPORT_KEYS, *STEP_COLUMNS, *export_columns.EVENT_COLUMNS,
              *export_columns.SESSION_COLUMNS):  # fmt: skip
        assert c.type in SQL and c.meaning and "|" not in c.meaning, c
        assert c.lo is None or c.hi is None or c.lo < c.hi, c
        assert not c.choices or c.type == "str", c
    assert column("fault").nullable and column("fault").type == "str"
    with pytest.raises(KeyError, match="no step column 'gear'"):
        column("gear")


def test_the_step_table_has_the_run_key_then_the_declared_columns() -> None:
    table = Step.__table__
    assert [c.name for c in table.columns] == ["session_run_id", *NAMES]
    assert [c.name for c in table.primary_key.columns] == ["session_run_id", "step"]
    for c in STEP_COLUMNS:
        stored = table.columns[c.name]
        assert isinstance(stored.type, SQL[c.type]), c.name
        assert stored.nullable == (c.nullable and not stored.primary_key), c.name


def test_the_writer_takes_the_declared_columns_and_checks_the_required_ones() -> None:
    assert VALUE_COLUMNS == NAMES
    assert set(REQUIRED) == {c.name for c in STEP_COLUMNS if not c.nullable}
    # The writer checks required values with one sum, so none of them may be text.
    assert all(column(name).type != "str" for name in REQUIRED)


def test_the_export_writes_the_run_keys_then_the_declared_columns() -> None:
    assert STEP_SCHEMA.names == [c.name for c in (*EXPORT_KEYS, *STEP_COLUMNS)]
    for c in (*EXPORT_KEYS, *STEP_COLUMNS):
        assert STEP_SCHEMA.field(c.name).type == ARROW[c.type], c.name


def test_the_simulated_drive_records_every_declared_column() -> None:
    from hcsf.study.simulated_drive import STEP_COLUMNS as DRIVE_COLUMNS

    assert ("step", "t", *DRIVE_COLUMNS) == step_columns.NAMES

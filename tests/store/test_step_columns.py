"""The step's one declaration: the table, the writer, the export and the docs follow it."""

from __future__ import annotations

import re
from pathlib import Path

import pyarrow as pa
import pytest
from sqlalchemy import Boolean, Float, Integer, Text

from hcsf.store import step_columns
from hcsf.store.export import STEP_SCHEMA
from hcsf.store.models import Step
from hcsf.store.step_columns import EXPORT_KEYS, NAMES, STEP_COLUMNS, column, markdown_table
from hcsf.store.steps import REQUIRED, VALUE_COLUMNS

DOC = Path(__file__).resolve().parents[2] / "docs" / "data-format.md"
SQL = {"int": Integer, "float": Float, "bool": Boolean, "str": Text}
ARROW = {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(), "str": pa.string()}


def _doc_steps_table() -> str:
    """The lines of the table under docs/data-format.md's steps.parquet heading."""
    text = DOC.read_text(encoding="utf-8")
    section = re.search(r"^## steps\.parquet.*?$(.*?)^## ", text, re.S | re.M)
    assert section, "docs/data-format.md has no steps.parquet section"
    rows = [line for line in section.group(1).splitlines() if line.startswith("|")]
    return "\n".join(rows) + "\n"


def test_the_docs_step_table_is_the_declaration() -> None:
    assert _doc_steps_table() == markdown_table()


def test_every_column_is_declared_once_with_a_type_and_a_meaning() -> None:
    assert len(set(NAMES)) == len(NAMES)
    assert NAMES[:2] == ("step", "t")
    for c in (*EXPORT_KEYS, *STEP_COLUMNS):
        assert c.type in SQL and c.meaning and "|" not in c.meaning, c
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

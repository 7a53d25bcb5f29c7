"""write_atomic: the final name only ever holds a whole file."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcsf.files import write_atomic


def test_writes_text_or_bytes_and_leaves_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "table.csv"
    assert write_atomic(path, "a,b\n1,2\n") == path
    assert path.read_text(encoding="utf-8") == "a,b\n1,2\n"
    write_atomic(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"
    assert [p.name for p in tmp_path.iterdir()] == ["table.csv"]


def test_a_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "monitor.safetensors"
    write_atomic(path, b"old")
    with pytest.raises(TypeError):
        write_atomic(path, object())  # type: ignore[arg-type]  # not bytes: fails mid-write
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["monitor.safetensors"]

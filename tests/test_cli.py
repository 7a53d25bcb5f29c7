"""The `hcsf` commands a lab runs in its first hour, and their one-line errors that change nothing."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from hcsf.cli import main
from hcsf.store import migrate


@pytest.fixture
def hcsf(tmp_path, monkeypatch, capsys):
    """Run `hcsf ARGS...` in-process on a fresh SQLite file; returns (exit code, stdout, stderr)."""
    db = tmp_path / "data" / "study.sqlite"
    monkeypatch.setenv("HCSF_DATABASE_URL", f"sqlite:///{db}")
    monkeypatch.setenv("HCSF_OPERATOR", "tester")

    def run(*args: str) -> tuple[int, str, str]:
        code = main(list(args))
        out, err = capsys.readouterr()
        return code, out, err

    run.db = db
    return run


def dump(db: Path) -> list:
    """Every row of every table, to show a failed command changed nothing."""
    with sqlite3.connect(db) as conn:
        tables = [
            r[0]
            for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table' ORDER BY name")
        ]
        return [(t, conn.execute(f'SELECT * FROM "{t}"').fetchall()) for t in tables]


def test_first_hour_of_a_lab(hcsf, tmp_path):
    assert hcsf("db", "upgrade")[0] == 0
    head = migrate.head_revision()
    assert hcsf("db", "current")[1].strip() == f"current: {head}  head: {head}"
    assert "protocol hcsf-racing ok" in hcsf("protocol", "check")[1]
    for i, skill in enumerate([2, 1, 3, 2, 2, 3, 1, 2, 2], start=1):
        assert hcsf("participant", "add", f"P{i:03d}", "--skill", str(skill))[0] == 0
        code, out, _ = hcsf("assign", f"P{i:03d}")
        assert code == 0 and out.startswith(f"P{i:03d} -> ")
    listing = hcsf("participant", "list")[1]
    assert "9 participants" in listing and "P009" in listing
    table = hcsf("balance")[1]
    assert "Number of participants" in table and "One-way ANOVA on skill" in table
    assert hcsf("audit", "verify")[1].strip() == (
        "every allocation replays from the stored seed and matches its audit row"
    )
    code, out, _ = hcsf("export", str(tmp_path / "export"))
    assert code == 0 and "exported 9 participants" in out
    assert (tmp_path / "export" / "steps.parquet").exists()
    assert "export" in hcsf("audit", "log", "--limit", "1")[1]


def test_override_with_reason(hcsf):
    hcsf("db", "upgrade")
    hcsf("participant", "add", "P001", "--skill", "2")
    code, out, _ = hcsf("assign", "P001", "--override", "lrsf", "--reason", "pilot")
    assert code == 0 and out.strip() == "P001 -> lrsf (LRSF) [override]"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("participant", "add", "P001", "--skill", "2"), "already registered"),
        (("participant", "add", "P002", "--skill", "6"), "skill 6 is out of range"),
        (("participant", "add", "P002", "--skill", "two"), "Invalid value for '--skill'"),
        (("participant", "add", "jane.doe@uni.edu", "--skill", "2"), "looks like a name or e-mail"),
        (("assign", "P001"), "already assigned"),
        (("assign", "P404"), "no participant 'P404'"),
        (("assign", "P001", "--override", "placebo", "--reason", "x"), "unknown condition 'placebo'"),
        (("assign", "P001", "--override", "hcsf"), "needs a reason"),
        (("assign", "P001", "--reason", "because"), "--reason applies only with --override"),
        (("participant", "frobnicate"), "No such command"),
    ],
)  # fmt: skip
def test_errors_are_one_line_exit_2_and_change_nothing(hcsf, args, message):
    hcsf("db", "upgrade")
    hcsf("participant", "add", "P001", "--skill", "2")
    hcsf("assign", "P001")
    before = dump(hcsf.db)
    code, out, err = hcsf(*args)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and err.startswith("error: ") and message in err
    assert dump(hcsf.db) == before


def test_commands_refuse_a_database_that_is_missing_or_behind(hcsf):
    code, _, err = hcsf("participant", "list")
    assert code == 2 and "run `hcsf db upgrade`" in err and not hcsf.db.exists()
    hcsf("db", "upgrade", "0001")
    code, _, err = hcsf("participant", "add", "P001", "--skill", "2")
    assert code == 2 and "revision 0001" in err
    hcsf("db", "upgrade")
    assert hcsf("participant", "add", "P001", "--skill", "2")[0] == 0


def test_a_broken_protocol_is_one_line(hcsf, protocol_dir, monkeypatch):
    (protocol_dir / "protocol.toml").write_text((protocol_dir / "protocol.toml").read_text().replace(
        "duration_min = 10", "duration_min = -1"))  # fmt: skip
    monkeypatch.setenv("HCSF_PROTOCOL_DIR", str(protocol_dir))
    code, _, err = hcsf("protocol", "check")
    assert (
        code == 2
        and "protocol.toml: sessions[1].duration_min" in err
        and len(err.splitlines()) == 1
    )


def test_downgrade_refuses_to_drop_rows_without_yes(hcsf):
    hcsf("db", "upgrade")
    hcsf("participant", "add", "P001", "--skill", "2")
    before = dump(hcsf.db)
    code, out, err = hcsf("db", "downgrade", "base")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "would delete " in err and "participant (1 rows)" in err and "audit_log (" in err
    assert f"rerun with --yes to go ahead (the database is first copied to {hcsf.db}." in err
    assert dump(hcsf.db) == before
    code, out, _ = hcsf("db", "downgrade", "base", "--yes")
    assert code == 0 and out.startswith(f"database: {migrate.head_revision()} -> None (backup: ")


def test_audit_verify_lists_every_problem_by_participant(hcsf):
    hcsf("db", "upgrade")
    for code in ("P001", "P002", "P003"):
        hcsf("participant", "add", code, "--skill", "2")
        hcsf("assign", code)
    with sqlite3.connect(hcsf.db) as conn:  # anyone with the file can drop the trigger
        conn.execute("DROP TRIGGER assignment_no_delete")
        conn.execute("DELETE FROM assignment WHERE sequence IN (2, 3)")
    code, out, err = hcsf("audit", "verify")
    lines = err.strip().splitlines()
    assert code == 2 and out == ""
    assert [line.split(":")[0] for line in lines[:-1]] == ["P002", "P003"]
    assert all("does not hold (deleted?)" in line for line in lines[:-1])
    assert lines[-1] == "error: audit verify found 2 problems (listed above)"

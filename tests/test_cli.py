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


# --- sessions ---------------------------------------------------------------------------------


def _lab_with(hcsf, *people: tuple[str, int, str | None]) -> None:
    """A database holding these (code, skill, group or None) participants."""
    assert hcsf("db", "upgrade")[0] == 0
    for code, skill, group in people:
        assert hcsf("participant", "add", code, "--skill", str(skill))[0] == 0
        if group:
            args = ("assign", code, "--override", group, "--reason", "test")
            assert hcsf(*args)[0] == 0


def test_session_run_refusals_are_one_line_exit_2_and_change_nothing(hcsf):
    _lab_with(hcsf, ("P001", 3, "hcsf"), ("P002", 2, None))
    before = dump(hcsf.db)
    cases = [
        (("P001", "1"), "no input source: pass --input wheel[:NAME]"),
        (("P001", "1", "--driver", "human"), "--driver must be synthetic:SKILL"),
        (("P001", "1", "--driver", "synthetic:3", "--rig", "carla"), "--rig must be one of"),
        (("P001", "2", "--driver", "synthetic:3"), "comes after session 1, not yet driven"),
        (("P002", "1", "--driver", "synthetic:3"), "'P002' has no group yet"),
        (("P404", "1", "--driver", "synthetic:3"), "no participant 'P404'"),
    ]
    for args, message in cases:
        code, out, err = hcsf("session", "run", *args)
        assert code == 2 and out == "", args
        assert err.startswith("error: ") and message in err and err.count("\n") == 1, err
    assert dump(hcsf.db) == before


def test_session_run_drives_on_the_wall_clock_and_session_list_shows_it(hcsf):
    _lab_with(hcsf, ("P001", 3, "hcsf"))
    code, out, err = hcsf("session", "run", "P001", "1", "--driver", "synthetic:3",
                          "--minutes-scale", "0.005", "--countdown", "0")  # fmt: skip
    assert code == 0, err
    assert out.startswith("session 1 of P001 (unassisted) completed: 1.5 s, 45 steps")
    assert "session 1 P001 [unassisted] completed 00:00 left" in err  # plain progress lines
    code, out, _ = hcsf("session", "run", "P001", "1", "--driver", "synthetic:3")
    assert code == 2
    listing = hcsf("session", "list")[1].splitlines()
    assert listing[0].split() == [
        "run", "code", "session", "condition", "status", "rig", "steps", "driven", "started"
    ]  # fmt: skip
    assert listing[1].split()[:8] == ["1", "P001", "1", "unassisted", "completed", "embedded",
                                      "45", "1.5"]  # fmt: skip
    assert listing[-1] == "1 session runs"


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "name"), [("SIGINT", "Ctrl-C"), ("SIGTERM", "SIGTERM")])
def test_ctrl_c_or_sigterm_stops_a_session_and_keeps_its_data(tmp_path, sig, name):
    """A real `hcsf session run` process sent SIGINT, as Ctrl-C does, or SIGTERM, as `kill` and
    `systemctl stop` do: the run is closed as aborted with every step, and the command exits 1
    saying how many steps are kept."""
    import os
    import signal
    import subprocess
    import sys
    import time

    db = tmp_path / "study.sqlite"
    env = {
        **os.environ,
        "HCSF_DATABASE_URL": f"sqlite:///{db}",
        "PYTHONPATH": os.pathsep.join(sys.path),
    }
    hcsf = [sys.executable, "-m", "hcsf.cli"]
    for args in (["db", "upgrade"], ["participant", "add", "P001", "--skill", "2"],
                 ["assign", "P001"]):  # fmt: skip
        subprocess.run([*hcsf, *args], env=env, check=True, capture_output=True)
    child = subprocess.Popen(
        [*hcsf, "session", "run", "P001", "1", "--driver", "synthetic:2", "--countdown", "0"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    steps = 0
    while time.monotonic() < deadline and child.poll() is None and steps < 60:
        time.sleep(0.2)
        if db.exists():
            with sqlite3.connect(db) as conn:
                steps = conn.execute("SELECT count(*) FROM step").fetchone()[0]
    child.send_signal(getattr(signal, sig))
    out, err = child.communicate(timeout=60)
    assert child.returncode == 1, err
    with sqlite3.connect(db) as conn:
        status, driven = conn.execute("SELECT status, duration_s FROM session_run").fetchone()
        stored = conn.execute("SELECT count(*) FROM step").fetchone()[0]
        [reason] = conn.execute(
            "SELECT json_extract(detail, '$.reason') FROM audit_log WHERE action = 'session_stop'"
        ).fetchone()
    assert status == "aborted" and stored >= steps >= 60
    assert driven == pytest.approx(stored / 30)
    assert out.startswith(f"session 1 of P001 (unassisted) aborted: {driven:.1f} s, {stored} steps")
    assert out.rstrip().endswith(f"; stopped by the operator ({name}); {stored} steps kept")
    assert reason == f"stopped by the operator ({name})"


def test_the_global_options_win_over_the_environment(hcsf, tmp_path, monkeypatch):
    # --db, --protocol and --operator reach the settings as given (the group's options are
    # passed on as text: docs/benchmarks.md, "CLI start"), else the HCSF_* variables do.
    import shutil

    from hcsf.protocol import packaged_protocol_dir

    own = tmp_path / "own protocol"
    shutil.copytree(packaged_protocol_dir(), own)
    toml = own / "protocol.toml"
    toml.write_text(toml.read_text().replace('id = "hcsf-racing"', 'id = "own-study"', 1))
    db = tmp_path / "given.sqlite"
    assert hcsf("--db", f"sqlite:///{db}", "db", "upgrade")[0] == 0
    assert db.exists() and not hcsf.db.exists()
    code, out, _ = hcsf("--protocol", str(own), "protocol", "check")
    assert code == 0 and out.startswith("protocol own-study ok")
    monkeypatch.setenv("HCSF_PROTOCOL_DIR", str(own))
    assert hcsf("protocol", "check")[1].startswith("protocol own-study ok")
    argv = ("--db", f"sqlite:///{db}", "--operator", "given-op", "participant", "add", "P1")
    assert hcsf(*argv, "--skill", "2")[0] == 0
    assert "given-op" in hcsf("--db", f"sqlite:///{db}", "audit", "log", "--limit", "1")[1]

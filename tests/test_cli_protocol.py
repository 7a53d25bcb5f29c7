"""The protocol is pinned to its study: `hcsf protocol show / adopt`, and the refusal of any
other protocol once the study has participants, on a real SQLite file through the real CLI."""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from hcsf.cli import main
from hcsf.protocol import fingerprint, load_protocol, packaged_protocol_dir
from tests.test_cli import dump

PACKAGED_SHA = load_protocol(packaged_protocol_dir()).sha256()


@pytest.fixture
def hcsf(tmp_path, monkeypatch, capsys):
    """`hcsf ARGS...` in-process on a migrated SQLite file; returns (exit code, stdout, stderr)."""
    db = tmp_path / "data" / "study.sqlite"
    monkeypatch.setenv("HCSF_DATABASE_URL", f"sqlite:///{db}")
    monkeypatch.setenv("HCSF_OPERATOR", "tester")
    monkeypatch.delenv("HCSF_PROTOCOL_DIR", raising=False)

    def run(*args: str) -> tuple[int, str, str]:
        code = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return code, out, err

    run.db = db
    assert run("db", "upgrade")[0] == 0
    return run


def edited_copy(
    folder: Path, old: str = "duration_min = 10", new: str = "duration_min = 12"
) -> Path:
    """A copy of the packaged protocol with one edit in protocol.toml."""
    shutil.copytree(packaged_protocol_dir(), folder)
    toml = folder / "protocol.toml"
    text = toml.read_text(encoding="utf-8")
    assert old in text
    toml.write_text(text.replace(old, new, 1), encoding="utf-8")
    return folder


def pin_of(db: Path) -> tuple[str, str]:
    """The study row's (protocol_sha256, protocol_source)."""
    with sqlite3.connect(db) as conn:
        return conn.execute("SELECT protocol_sha256, protocol_source FROM study").fetchone()


def audit_rows(db: Path, action: str) -> list[tuple[str, dict]]:
    with sqlite3.connect(db) as conn:
        rows = conn.execute(
            "SELECT actor, detail FROM audit_log WHERE action = ? ORDER BY id", (action,)
        ).fetchall()
    return [(actor, json.loads(detail)) for actor, detail in rows]


def one_line_error(result: tuple[int, str, str]) -> str:
    code, out, err = result
    assert code == 2 and out == "" and err.startswith("error: "), result
    assert len(err.strip().splitlines()) == 1, err
    return err


def test_assign_run_from_a_folder_holding_a_study_protocol_cannot_change_the_study(hcsf, tmp_path):
    assert hcsf("participant", "add", "P001", "--skill", "2")[0] == 0
    elsewhere = tmp_path / "elsewhere"
    edited_copy(elsewhere / "study_protocol")
    env = {k: v for k, v in os.environ.items() if k != "HCSF_PROTOCOL_DIR"}

    def hcsf_in_elsewhere(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "hcsf.cli", *args], cwd=elsewhere, env=env,
                              capture_output=True, text=True, timeout=120)  # fmt: skip

    assert hcsf_in_elsewhere("assign", "P001").returncode == 0
    assert hcsf_in_elsewhere("participant", "add", "P002", "--skill", "3").returncode == 0
    assert pin_of(hcsf.db) == (PACKAGED_SHA, "packaged")
    assert audit_rows(hcsf.db, "protocol_changed") == []
    shown = hcsf_in_elsewhere("protocol", "show").stdout.splitlines()[0]
    assert shown.startswith(f"protocol hcsf-racing {PACKAGED_SHA} in use: the copy pinned")


def test_another_protocol_folder_is_refused_naming_both_fingerprints_and_folders(
    hcsf, tmp_path, monkeypatch
):
    hcsf("participant", "add", "P001", "--skill", "2")
    lab = edited_copy(tmp_path / "lab protocol")
    lab_sha = load_protocol(lab).sha256()
    before = dump(hcsf.db)
    err = one_line_error(hcsf("--protocol", lab, "assign", "P001"))
    assert (
        f"study 'hcsf-racing' (1 participants) is pinned to protocol {fingerprint(PACKAGED_SHA)} "
        f"(from packaged), but protocol {fingerprint(lab_sha)} (from {lab.resolve()}) was loaded"
        in err
    )
    assert f"run `hcsf protocol adopt {lab.resolve()} --yes`" in err
    monkeypatch.setenv("HCSF_PROTOCOL_DIR", str(lab))
    for command in (("participant", "list"), ("balance",), ("protocol", "check")):
        assert fingerprint(lab_sha) in one_line_error(hcsf(*command))
    assert dump(hcsf.db) == before


def test_adopt_without_yes_changes_nothing_and_with_yes_pins_the_study_audited(hcsf, tmp_path):
    hcsf("participant", "add", "P001", "--skill", "2")
    lab = edited_copy(tmp_path / "lab")
    lab_sha = load_protocol(lab).sha256()
    before = dump(hcsf.db)
    err = one_line_error(hcsf("protocol", "adopt", lab))
    assert f"to protocol {fingerprint(lab_sha)} (from {lab.resolve()}) in place of protocol " in err
    assert "nothing was changed; rerun with --yes" in err and dump(hcsf.db) == before

    code, out, _ = hcsf("protocol", "adopt", lab, "--yes")
    assert code == 0 and out.startswith("study hcsf-racing (1 participants) now pinned to")
    assert pin_of(hcsf.db) == (lab_sha, str(lab.resolve()))
    [(actor, detail)] = audit_rows(hcsf.db, "protocol_adopted")
    assert actor == "tester" and detail == {
        "old_sha256": PACKAGED_SHA, "new_sha256": lab_sha, "old_source": "packaged",
        "source": str(lab.resolve()), "participants": 1,
    }  # fmt: skip
    with sqlite3.connect(hcsf.db) as conn:  # the protocol tables follow: session 2 is 12 min
        assert conn.execute(
            "SELECT duration_s FROM protocol_session WHERE number = 2"
        ).fetchone() == (720.0,)
    # from now on the pinned copy is the one in use, and the packaged one is the stranger
    assert hcsf("protocol", "show")[1].startswith(f"protocol hcsf-racing {lab_sha} in use")
    assert hcsf("assign", "P001")[0] == 0
    assert "(from packaged) was loaded" in one_line_error(
        hcsf("--protocol", packaged_protocol_dir(), "participant", "list")
    )
    code, out, _ = hcsf("protocol", "adopt", lab, "--yes")
    assert code == 0 and "already; nothing changed" in out
    assert len(audit_rows(hcsf.db, "protocol_adopted")) == 1


def test_a_protocol_folder_that_fails_validation_never_replaces_the_pinned_one(hcsf, tmp_path):
    broken = edited_copy(tmp_path / "broken", "duration_min = 10", "duration_min = -1")
    # a study without participants would follow a valid folder, never a broken one
    assert hcsf("protocol", "adopt", packaged_protocol_dir(), "--yes")[0] == 0
    before = dump(hcsf.db)
    for args in (
        ("protocol", "adopt", broken, "--yes"),
        ("--protocol", broken, "participant", "add", "P001", "--skill", "2"),
    ):
        assert "protocol.toml: sessions[1].duration_min" in one_line_error(hcsf(*args))
    hcsf("participant", "add", "P001", "--skill", "2")
    hcsf("assign", "P001")
    before = dump(hcsf.db)
    for args in (("protocol", "adopt", broken, "--yes"), ("--protocol", broken, "assign", "P001")):
        assert "protocol.toml: sessions[1].duration_min" in one_line_error(hcsf(*args))
    assert dump(hcsf.db) == before and pin_of(hcsf.db) == (PACKAGED_SHA, "packaged")


def test_adopting_a_protocol_that_drops_a_condition_in_use_is_refused_whole(hcsf, tmp_path):
    hcsf("participant", "add", "P001", "--skill", "2")
    hcsf("assign", "P001", "--override", "lrsf", "--reason", "pilot")
    fewer = tmp_path / "fewer"
    shutil.copytree(packaged_protocol_dir(), fewer)
    toml = fewer / "protocol.toml"
    start = toml.read_text().index('[[conditions]]\ncode = "lrsf"')
    text = toml.read_text()
    end = text.index("[[", start + 2)
    toml.write_text(text[:start] + text[end:])
    before = dump(hcsf.db)
    err = one_line_error(hcsf("protocol", "adopt", fewer, "--yes"))
    assert "removes condition 'lrsf', but recorded data refers to it" in err
    assert dump(hcsf.db) == before


def test_a_study_without_participants_follows_its_protocol_folder(hcsf, tmp_path):
    lab = edited_copy(tmp_path / "lab")
    assert hcsf("protocol", "adopt", lab, "--yes")[1].startswith(
        "study hcsf-racing (0 participants) now pinned to"
    )
    assert (
        hcsf("--protocol", packaged_protocol_dir(), "participant", "add", "P001", "--skill", "2")[0]
        == 0
    )
    assert pin_of(hcsf.db) == (PACKAGED_SHA, "packaged")
    [(actor, detail)] = audit_rows(hcsf.db, "protocol_changed")
    assert actor == "tester" and (detail["old_source"], detail["source"]) == (
        str(lab.resolve()),
        "packaged",
    )


def test_protocol_show_says_which_protocol_is_in_use(hcsf, tmp_path):
    first = hcsf("protocol", "show")[1].splitlines()[0]
    assert first == (
        f"protocol hcsf-racing {PACKAGED_SHA} in use: the protocol shipped in the package "
        "(packaged): no study in the database yet; not pinned yet (the first command that "
        "writes the study pins it)"
    )
    hcsf("participant", "add", "P001", "--skill", "2")
    first = hcsf("protocol", "show")[1].splitlines()[0]
    assert "the copy pinned to study 'hcsf-racing' in the database (from packaged)" in first
    assert first.endswith("the study's pinned protocol (1 participants)")
    code, out, _ = hcsf("protocol", "show", "--json")
    assert code == 0 and json.loads(out)["study"]["id"] == "hcsf-racing"
    assert (
        f"fingerprint {fingerprint(PACKAGED_SHA)} (from packaged)" in hcsf("protocol", "check")[1]
    )


def test_several_studies_in_one_database_need_a_named_protocol(hcsf, tmp_path):
    own = edited_copy(tmp_path / "own", 'id = "hcsf-racing"', 'id = "own-study"')
    hcsf("participant", "add", "P001", "--skill", "2")
    assert hcsf("--protocol", own, "participant", "add", "Q001", "--skill", "2")[0] == 0
    err = one_line_error(hcsf("participant", "list"))
    assert "holds 2 studies (hcsf-racing, own-study): name the protocol" in err
    out = hcsf("--protocol", own, "participant", "list")[1]
    assert "Q001" in out and "P001" not in out


def test_serve_refuses_a_folder_other_than_the_pin_before_it_opens_the_port(hcsf, tmp_path):
    from tests.web.conftest import free_port

    hcsf("participant", "add", "P001", "--skill", "2")
    lab = edited_copy(tmp_path / "lab")
    err = one_line_error(hcsf("--protocol", lab, "serve", "--port", str(free_port())))
    assert f"(from {lab.resolve()}) was loaded; refused" in err


def test_a_pinned_copy_that_no_longer_validates_or_matches_its_fingerprint_is_refused(hcsf):
    hcsf("participant", "add", "P001", "--skill", "2")
    with sqlite3.connect(hcsf.db) as conn:  # anyone with the file can edit the row
        conn.execute(
            "UPDATE study SET protocol = json_set(protocol, '$.sessions[1].duration_min', 99)"
        )
    err = one_line_error(hcsf("participant", "list"))
    assert f"no longer matches its fingerprint {fingerprint(PACKAGED_SHA)}" in err
    assert f"`hcsf protocol adopt {packaged_protocol_dir()} --yes`" in err
    with sqlite3.connect(hcsf.db) as conn:
        conn.execute("UPDATE study SET protocol = json_remove(protocol, '$.sessions')")
    assert "no longer validates (sessions: Field required)" in one_line_error(hcsf("balance"))
    assert hcsf("protocol", "adopt", packaged_protocol_dir(), "--yes")[0] == 0
    assert hcsf("participant", "list")[0] == 0

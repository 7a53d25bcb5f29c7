"""An export stopped before it finished leaves `.NAME.partial`: the next export of any name
into the same folder removes it and says so, one still running is left alone, and the
analysis never takes either for an export."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sqlalchemy import Engine

from hcsf.protocol import Protocol
from hcsf.store import migrate
from hcsf.store.db import make_engine, transaction
from hcsf.store.export import INCOMPLETE_MARKER, ExportError, export_study
from hcsf.store.session_models import SessionRun
from hcsf.store.steps import StepWriter
from hcsf.store.studies import ensure_study
from hcsf_analysis.load import ExportError as AnalysisExportError
from hcsf_analysis.load import load_export
from tests.store.helpers import make_run, step_row


@pytest.fixture
def study_file(tmp_path: Path, protocol: Protocol) -> tuple[str, Engine]:
    """A SQLite study with two completed sessions (6,000 steps): an export takes a while."""
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    engine = make_engine(url)
    migrate.upgrade(engine)
    with transaction(engine) as s:
        study_id = ensure_study(s, protocol, "tester").id
    for code in ("P001", "P002"):
        run_id = make_run(engine, study_id, code)
        with StepWriter(engine, run_id) as writer:
            writer.extend(step_row(i) for i in range(3000))
        with transaction(engine) as s:
            run = s.get(SessionRun, run_id)
            run.status, run.duration_s = "completed", 100.0
    yield url, engine
    engine.dispose()


def start_export(url: str, target: Path) -> subprocess.Popen:
    """`hcsf export TARGET` as its own process, as a lab runs it."""
    env = {k: v for k, v in os.environ.items() if k != "HCSF_PROTOCOL_DIR"}
    command = [sys.executable, "-m", "hcsf.cli", "--db", url, "export", str(target)]
    return subprocess.Popen(
        command, cwd=target.parent, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )


def wait_until_writing(export: subprocess.Popen, target: Path) -> Path:
    """Wait until the export has locked its staging folder; return that folder."""
    staging = target.with_name(f".{target.name}.partial")
    deadline = time.monotonic() + 120
    while not (staging / INCOMPLETE_MARKER).exists():
        if export.poll() is not None:
            pytest.fail(f"the export ended before it was caught: {export.communicate()}")
        assert time.monotonic() < deadline, "the export never started writing"
        time.sleep(0.002)
    return staging


def test_a_killed_export_is_removed_by_the_next_export_and_never_analysed(
    study_file, tmp_path, run_cli
):
    url, _ = study_file
    export = start_export(url, tmp_path / "monday")
    staging = wait_until_writing(export, tmp_path / "monday")
    export.kill()
    export.wait()
    assert staging.is_dir() and not (tmp_path / "monday").exists()
    with pytest.raises(AnalysisExportError, match="an unfinished export"):
        load_export(staging)

    code, out, err = run_cli("--db", url, "export", tmp_path / "tuesday")
    assert code == 0, err
    assert f"removed {staging}: an unfinished export" in out
    assert "exported 0 participants, 2 sessions, 6000 steps" in out
    assert not staging.exists()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    assert len(load_export(tmp_path / "tuesday").steps) == 6000


def test_an_export_still_running_is_left_alone(study_file, tmp_path, protocol):
    url, engine = study_file
    export = start_export(url, tmp_path / "slow")
    staging = wait_until_writing(export, tmp_path / "slow")
    export.send_signal(signal.SIGSTOP)
    try:
        summary = export_study(engine, protocol.study.id, tmp_path / "fast", "tester")
        assert summary.removed == () and staging.is_dir()
        with pytest.raises(ExportError, match=r"another `hcsf export` to .* is running"):
            export_study(engine, protocol.study.id, tmp_path / "slow", "tester")
    finally:
        export.send_signal(signal.SIGCONT)
    out, err = export.communicate(timeout=120)
    assert export.returncode == 0, err
    assert b"exported 0 participants, 2 sessions, 6000 steps" in out
    assert not staging.exists() and not (tmp_path / "slow" / INCOMPLETE_MARKER).exists()
    assert len(load_export(tmp_path / "slow").steps) == 6000


def test_leftovers_of_older_versions_go_and_other_folders_stay(engine, study_id, tmp_path):
    old = tmp_path / ".march.partial"  # what a killed export of an earlier version left
    old.mkdir()
    (old / "participants.csv").write_text("participant,group,skill,assigned_at\n")
    (old / "sessions.csv").write_text("")
    notes = tmp_path / ".notes.partial"  # somebody's own folder: not an export's
    notes.mkdir()
    (notes / "todo.txt").write_text("keep me")
    empty = tmp_path / ".empty.partial"
    empty.mkdir()
    summary = export_study(engine, study_id, tmp_path / "april", "tester")
    assert summary.removed == (old,) and not old.exists()
    assert (notes / "todo.txt").read_text() == "keep me" and empty.is_dir()
    with pytest.raises(AnalysisExportError, match="an unfinished export"):
        load_export(notes)


def test_partial_names_are_not_export_names(engine, study_id, tmp_path):
    folder = tmp_path / "exports"
    folder.mkdir()
    with pytest.raises(ExportError, match="kept for unfinished exports"):
        export_study(engine, study_id, folder / ".may.partial", "tester")
    assert list(folder.iterdir()) == []

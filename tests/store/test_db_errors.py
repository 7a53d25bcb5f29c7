"""Every database error names the file or URL and the cause; a refused command creates nothing."""

from __future__ import annotations

import os
import shutil
import socket
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from hcsf.cli import main
from hcsf.protocol import packaged_protocol_dir
from hcsf.store import db as store_db
from hcsf.store import migrate
from hcsf.store.db import make_engine, transaction
from hcsf.store.participants import add_participant
from hcsf.store.studies import ensure_study

REPO_ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def hcsf(monkeypatch, capsys):
    """`hcsf ARGS...` in-process on the database URL given; returns (exit code, stdout, stderr)."""

    def run(url: str, *args: str) -> tuple[int, str, str]:
        monkeypatch.setenv("HCSF_DATABASE_URL", url)
        code = main(list(args))
        out, err = capsys.readouterr()
        return code, out, err

    return run


def _study_file(folder: Path, protocol, codes=("P001",)) -> Path:
    """A migrated SQLite study in `folder` with participants `codes`, closed (no -wal, -shm)."""
    path = folder / "study.sqlite"
    engine = make_engine(f"sqlite:///{path}")
    migrate.upgrade(engine)
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "tester")
        for code in codes:
            add_participant(s, study.id, code, 2, "tester")
    engine.dispose()
    return path


@pytest.mark.parametrize(
    "args", [("participant", "list"), ("assign", "P001"), ("db", "current"), ("db", "downgrade")]
)
def test_a_missing_database_is_refused_and_nothing_is_created(hcsf, tmp_path, args):
    path = tmp_path / "no" / "such" / "folder" / "study.sqlite"
    code, out, err = hcsf(f"sqlite:///{path}", *args)
    assert code == 2 and out == ""
    assert err.strip() == f"error: no study database at {path}; run `hcsf db upgrade` to create it"
    assert list(tmp_path.iterdir()) == []


def test_a_file_that_is_not_a_database_is_named(hcsf, tmp_path):
    path = tmp_path / "study.sqlite"
    path.write_bytes(b"participant,skill\nP001,2\n" * 100)
    code, _, err = hcsf(f"sqlite:///{path}", "participant", "list")
    assert code == 2
    assert f"database {path} is not a SQLite database file" in err
    assert path.read_bytes() == b"participant,skill\nP001,2\n" * 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.sqlite"]


def test_a_locked_database_says_nothing_was_written_and_to_rerun(
    hcsf, tmp_path, protocol, monkeypatch
):
    path = _study_file(tmp_path, protocol)
    monkeypatch.setattr(store_db, "BUSY_TIMEOUT_S", 1)
    other = sqlite3.connect(path, isolation_level=None)
    other.execute("BEGIN IMMEDIATE")  # another program holds the write lock
    try:
        code, _, err = hcsf(f"sqlite:///{path}", "participant", "add", "P002", "--skill", "3")
    finally:
        other.execute("ROLLBACK")
        other.close()
    assert code == 2
    assert err.strip() == (
        f"error: database {path} is locked: another program held its write lock for over 1 s; "
        "nothing was written, so the command can be rerun"
    )
    assert hcsf(f"sqlite:///{path}", "participant", "add", "P002", "--skill", "3")[0] == 0


def _unprivileged(args: list[str]) -> list[str]:
    """`args` run without root's power to ignore file permissions (as root: setpriv)."""
    if os.geteuid() != 0:
        return args
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root without setpriv (util-linux): cannot drop CAP_DAC_OVERRIDE")
    return [setpriv, "--bounding-set=-dac_override,-dac_read_search", "--", *args]


def _hcsf_process(path: Path, *args: str) -> subprocess.CompletedProcess:
    env = {
        **os.environ,
        "HCSF_DATABASE_URL": f"sqlite:///{path}",
        "HCSF_PROTOCOL_DIR": str(packaged_protocol_dir()),
        "PYTHONPATH": os.pathsep.join([str(REPO_ROOT / "platform"), os.environ.get("PYTHONPATH", "")]),
    }  # fmt: skip
    return subprocess.run(
        _unprivileged([sys.executable, "-m", "hcsf.cli", *args]),
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.parametrize("folder_read_only", [False, True], ids=["file", "file-and-folder"])
def test_a_read_only_wal_database_can_be_listed_but_not_written(
    tmp_path, protocol, folder_read_only
):
    folder = tmp_path / "lab"
    folder.mkdir()
    path = _study_file(folder, protocol)
    before = path.read_bytes()
    path.chmod(0o444)
    if folder_read_only:
        folder.chmod(0o555)
    try:
        listed = _hcsf_process(path, "participant", "list")
        added = _hcsf_process(path, "participant", "add", "P002", "--skill", "3")
        left = sorted(p.name for p in folder.iterdir())
    finally:
        folder.chmod(0o755)
        path.chmod(0o644)
    assert listed.returncode == 0, listed.stderr
    assert "P001" in listed.stdout and "1 participants" in listed.stdout
    assert added.returncode == 2
    why = "the file is not writable"
    assert added.stderr.strip() == (
        f"error: database {path} is read-only ({why}); "
        "nothing was written, so the command can be rerun"
    )
    assert path.read_bytes() == before
    if folder_read_only:
        assert left == ["study.sqlite"]  # nothing created: no -wal, no -shm


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_postgresql_is_named_without_its_password(hcsf):
    url = f"postgresql+psycopg://lab:s3cret@127.0.0.1:{_free_port()}/study"
    code, _, err = hcsf(url, "participant", "list")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert err.startswith(
        f"error: database postgresql+psycopg://lab:***@127.0.0.1:{url.split(':')[3]}"
    )
    assert "s3cret" not in err and "refused" in err.lower()


def test_creating_a_database_in_a_read_only_folder_says_so(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        done = _hcsf_process(folder / "study.sqlite", "db", "upgrade")
    finally:
        folder.chmod(0o755)
    assert done.returncode == 2
    assert done.stderr.strip() == (
        f"error: cannot create the database {folder / 'study.sqlite'}: Permission denied"
    )
    assert list(folder.iterdir()) == []


def test_session_list_writes_nothing_even_for_a_run_without_a_runner(tmp_path, protocol):
    """A listing checks a dead runner's lock without writing (nothing in a read-only folder, as
    nothing on a full disk): the run is shown as `running*`, and every file is as it was."""
    from hcsf.store.run_lock import RunLock
    from hcsf.study.assignment import override
    from hcsf.study.schedule import start_session

    folder = tmp_path / "lab"
    folder.mkdir()
    path = _study_file(folder, protocol)
    engine = make_engine(f"sqlite:///{path}")
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "tester")
        override(s, protocol, study, "P001", "hcsf", "test fixture", "tester")
        run_id = start_session(s, protocol, study, "P001", 1, "embedded", "tester").id
    dead = RunLock(engine, run_id)  # what a killed runner leaves: its lock file, free
    assert dead.acquire()
    dead.release()
    engine.dispose()
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    for p in folder.iterdir():
        p.chmod(0o444)
    folder.chmod(0o555)
    try:
        listed = _hcsf_process(path, "session", "list")
    finally:
        folder.chmod(0o755)
        for p in folder.iterdir():
            p.chmod(0o644)
    assert listed.returncode == 0, listed.stderr
    assert "running*" in listed.stdout and "no runner holds this run" in listed.stdout
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before

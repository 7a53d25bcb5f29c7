"""Shared fixtures: the default protocol, real SQLite files, and a throw-away PostgreSQL 15 server."""

from __future__ import annotations

import itertools
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import Engine, text

from hcsf.protocol import Protocol, load_protocol, packaged_protocol_dir
from hcsf.store import migrate
from hcsf.store.db import make_engine

PG_BIN = Path(os.environ.get("HCSF_PG_BIN", "/usr/lib/postgresql/15/bin"))


@pytest.fixture(scope="session")
def protocol() -> Protocol:
    return load_protocol(packaged_protocol_dir())


@pytest.fixture
def protocol_dir(tmp_path: Path) -> Path:
    """A private copy of study_protocol/ that a test may edit."""
    target = tmp_path / "study_protocol"
    shutil.copytree(packaged_protocol_dir(), target)
    return target


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'study.sqlite'}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _as_postgres_user(cmd: list[str], user: str | None) -> list[str]:
    return ["runuser", "-u", user, "--", *cmd] if user else cmd


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[str]:
    """A PostgreSQL 15 cluster in a temporary folder on a loopback port; yields its base URL.

    As root the server runs as the `postgres` user (PostgreSQL refuses root).
    """
    initdb = PG_BIN / "initdb"
    if not initdb.exists():
        pytest.fail(f"PostgreSQL server binaries not found at {PG_BIN}; run `make test` as root")
    user = None
    if os.getuid() == 0:
        user = "postgres"
        try:
            pwd.getpwnam(user)
        except KeyError:
            subprocess.run(["useradd", "--system", "--no-create-home", user], check=True)
    root = Path(tempfile.mkdtemp(prefix="hcsf-pg-"))
    data = root / "data"
    if user:
        shutil.chown(root, user)
    port = _free_port()
    run = lambda cmd: subprocess.run(  # noqa: E731
        _as_postgres_user(cmd, user), check=True, capture_output=True, text=True
    )
    run([str(initdb), "-A", "trust", "-U", "postgres", "-D", str(data)])
    options = f"-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off"
    run(
        [
            str(PG_BIN / "pg_ctl"),
            "-D",
            str(data),
            "-o",
            options,
            "-l",
            str(root / "log"),
            "-w",
            "start",
        ]
    )
    try:
        yield f"postgresql+psycopg://postgres@127.0.0.1:{port}"
    finally:
        subprocess.run(
            _as_postgres_user(
                [str(PG_BIN / "pg_ctl"), "-D", str(data), "-m", "fast", "-w", "stop"], user
            ),
            capture_output=True,
        )
        shutil.rmtree(root, ignore_errors=True)


_databases = itertools.count()


@pytest.fixture
def postgres_url(postgres_server: str) -> Iterator[str]:
    """A fresh, empty database on the throw-away server."""
    name = f"hcsf_test_{os.getpid()}_{next(_databases)}"
    admin = make_engine(f"{postgres_server}/postgres").execution_options(
        isolation_level="AUTOCOMMIT"
    )
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    yield f"{postgres_server}/{name}"
    with admin.connect() as conn:
        conn.execute(text(f'DROP DATABASE "{name}" WITH (FORCE)'))
    admin.dispose()


@pytest.fixture(params=["sqlite", "postgres"])
def db_url(request: pytest.FixtureRequest) -> str:
    """Each test that takes it runs once on a SQLite file and once on PostgreSQL."""
    if request.param == "sqlite":
        return request.getfixturevalue("sqlite_url")
    return request.getfixturevalue("postgres_url")


@pytest.fixture
def engine(db_url: str) -> Iterator[Engine]:
    """An engine on a database migrated to the newest revision."""
    eng = make_engine(db_url)
    migrate.upgrade(eng)
    yield eng
    eng.dispose()


@pytest.fixture
def study_id(engine: Engine, protocol: Protocol) -> str:
    """The default protocol's study, created in the test database."""
    from hcsf.store.db import transaction
    from hcsf.store.studies import ensure_study

    with transaction(engine) as s:
        return ensure_study(s, protocol, "tester").id


@pytest.fixture
def lrsf_participant(study_id: str, engine: Engine, protocol: Protocol) -> str:
    """Participant P001 (skill 2) put in the LRSF group by an audited override; the study id."""
    from hcsf.store.db import transaction
    from hcsf.store.models import Study
    from hcsf.store.participants import add_participant
    from hcsf.study.assignment import override

    with transaction(engine) as s:
        add_participant(s, study_id, "P001", 2, "t")
        override(s, protocol, s.get(Study, study_id), "P001", "lrsf", "test fixture", "t")
    return study_id


@pytest.fixture
def run_cli(capsys):
    """Run `hcsf ARGS...` through the real entry point; returns (exit code, stdout, stderr)."""
    from hcsf.cli import main

    def run(*args: str) -> tuple[int, str, str]:
        code = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return code, out, err

    return run


@pytest.fixture(scope="session")
def smoke_config() -> Path:
    """The shipped smoke training configuration (a tiny monitor in seconds)."""
    from hcsf.safety.training.config import packaged_config

    return packaged_config("smoke")


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory: pytest.TempPathFactory, smoke_config: Path) -> Path:
    """Output folder of `hcsf train --config <smoke> --out DIR` (run once per test session)."""
    from hcsf.cli import main

    out = tmp_path_factory.mktemp("smoke") / "run"
    assert main(["train", "--config", str(smoke_config), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def track():
    """The default circuit shipped in the package (hcsf-ring), loaded once."""
    from hcsf.sim.track_io import default_circuit

    return default_circuit()


@pytest.fixture(scope="session")
def smoke_monitor(smoke_run: Path) -> Path:
    """The tiny monitor the smoke run trained: right layout, car and track, little skill."""
    return smoke_run / "monitor.safetensors"


@pytest.fixture
def modules_after():
    """Run Python `code` in a fresh interpreter (this tree's `hcsf` first on the path, the
    test's environment otherwise) and return the names of the modules it had loaded at exit."""
    import sys

    import hcsf

    source_root = str(Path(hcsf.__file__).resolve().parents[1])

    def run(code: str, env: dict[str, str] | None = None) -> set[str]:
        paths = [source_root, *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
        report = "import sys as _s; print('\\n'.join(sorted(_s.modules)))"
        done = subprocess.run(
            [sys.executable, "-c", f"{code}\n{report}"],
            env={**os.environ, **(env or {}), "PYTHONPATH": os.pathsep.join(paths)},
            capture_output=True,
            text=True,
        )
        assert done.returncode == 0, done.stderr
        return set(done.stdout.split())

    return run

"""A run's lock: held by a live process, free once it dies, its closing reserve, and checks that
write nothing (a listing on a full disk or in a read-only folder)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from sqlalchemy import select, text

from hcsf.store import migrate
from hcsf.store.db import DatabaseError, make_engine, read_only, spare_room, transaction
from hcsf.store.models import AuditLog
from hcsf.store.participants import add_participant
from hcsf.store.run_lock import RESERVE_BYTES, RunLock, is_orphan, sweep_orphans
from hcsf.store.session_models import SessionRun
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import override
from hcsf.study.schedule import start_session

HOLDER = """
import sys, time
from hcsf.store.db import make_engine
from hcsf.store.run_lock import RunLock

lock = RunLock(make_engine(sys.argv[1]), int(sys.argv[2]))
assert lock.acquire()
lock.reserve()
print("held", flush=True)
time.sleep(600)
"""


@pytest.fixture
def engine(sqlite_url, protocol):
    eng = make_engine(sqlite_url)
    migrate.upgrade(eng)
    yield eng
    eng.dispose()


def _running_run(engine, protocol) -> int:
    """P001's session 1, opened as a runner opens it, with no runner holding its lock."""
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "t")
        add_participant(s, study.id, "P001", 3, "t")
        override(s, protocol, study, "P001", "hcsf", "test fixture", "t")
        return start_session(s, protocol, study, "P001", 1, "embedded", "t").id


def _holder(engine, run_id: int) -> subprocess.Popen:
    """Another process that holds the run's lock (and its reserve) until it is killed."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    url = engine.url.render_as_string(hide_password=False)
    child = subprocess.Popen([sys.executable, "-c", textwrap.dedent(HOLDER), url, str(run_id)],
                             env=env, stdout=subprocess.PIPE, text=True)  # fmt: skip
    assert child.stdout.readline() == "held\n"
    return child


def test_a_lock_held_by_a_live_process_is_no_orphan_and_free_once_it_is_killed(engine, protocol):
    run_id = _running_run(engine, protocol)
    child = _holder(engine, run_id)
    lock = RunLock(engine, run_id)
    try:
        assert lock.path.stat().st_size >= RESERVE_BYTES  # the closing reserve, on this disk
        assert not is_orphan(engine, run_id) and not lock.acquire()
        assert sweep_orphans(engine, protocol.study.id, "t", 30) == []
    finally:
        child.kill()
        child.wait()
    assert is_orphan(engine, run_id)
    assert sweep_orphans(engine, protocol.study.id, "sweeper", 30) == [run_id]
    assert not lock.path.exists()  # a dead runner's reserve is given back with its lock file
    with read_only(engine) as s:
        assert s.get(SessionRun, run_id).status == "interrupted"
        stop = s.scalars(select(AuditLog).where(AuditLog.action == "session_stop")).one()
    assert stop.actor == "sweeper" and "its run lock was free" in stop.detail["reason"]


def test_checking_a_run_without_a_lock_file_creates_nothing(engine, protocol):
    run_id = _running_run(engine, protocol)
    path = RunLock(engine, run_id).path
    assert not path.exists()
    assert is_orphan(engine, run_id)
    assert not path.exists()  # a listing writes nothing: a full disk cannot make it fail


def test_the_reserve_is_freed_before_a_close_on_a_full_disk(engine, protocol):
    lock = RunLock(engine, _running_run(engine, protocol))
    assert lock.acquire()
    try:
        lock.reserve()
        assert os.stat(lock.path).st_blocks * 512 >= RESERVE_BYTES  # allocated, not sparse
        assert lock.free_reserve()
        assert os.stat(lock.path).st_size < 4096 and not lock.free_reserve()
    finally:
        lock.release(remove=True)
    assert not Path(lock.path).exists()


def test_spare_room_lets_a_write_past_sqlites_page_limit_and_puts_the_limit_back(engine):
    """A database at its `PRAGMA max_page_count` refuses a write ("database or disk is full");
    `spare_room` lets that one write use a few pages more, then the limit holds again."""
    from sqlalchemy import event

    with engine.connect() as conn:
        pages = conn.exec_driver_sql("PRAGMA page_count").scalar()
    full = make_engine(engine.url.render_as_string(hide_password=False))
    event.listen(full, "connect",
                 lambda dbapi, _: dbapi.execute(f"PRAGMA max_page_count={pages}"))  # fmt: skip
    row = {"action": "x", "actor": "t", "detail": {"padding": "x" * 20_000}}  # 5 pages of text
    try:
        with pytest.raises(DatabaseError, match="database or disk is full"), transaction(full) as s:
            s.add(AuditLog(**row))
        with spare_room(full) as s:
            s.add(AuditLog(**row))
        # the limit is back (SQLite keeps it at no less than the pages now in use)
        with pytest.raises(DatabaseError, match="database or disk is full"), transaction(full) as s:
            s.add(AuditLog(**row))
    finally:
        full.dispose()
    with read_only(engine) as s:
        assert len(s.scalars(select(AuditLog).where(AuditLog.action == "x")).all()) == 1


def test_a_postgres_lock_lost_with_its_connection_is_taken_again(postgres_url, protocol):
    """PostgreSQL drops an advisory lock with its connection (a restarted server, here the
    connection's backend terminated): `keep` takes it again before a sweep can take the live
    run for a dead one, and says False once another process took it and closed the run."""
    engine = make_engine(postgres_url)
    migrate.upgrade(engine)
    try:
        run_id = _running_run(engine, protocol)
        lock = RunLock(engine, run_id)
        assert lock.acquire() and lock.keep()

        def cut() -> None:  # the lock's connection ends, as on a server restart
            pid = lock._conn.execute(text("SELECT pg_backend_pid()")).scalar()
            lock._conn.commit()
            with engine.connect() as other:
                other.execute(text("SELECT pg_terminate_backend(:p)"), {"p": pid})
                other.commit()

        cut()
        assert lock.keep()  # taken again on a new connection
        assert not RunLock(engine, run_id).acquire() and not is_orphan(engine, run_id)
        cut()
        assert sweep_orphans(engine, protocol.study.id, "sweeper", 30) == [run_id]
        assert not lock.keep()  # free again, but the run was closed meanwhile
        lock.release()
    finally:
        engine.dispose()

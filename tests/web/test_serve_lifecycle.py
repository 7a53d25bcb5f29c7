"""How a session ends when `hcsf serve` itself ends: real server processes, real signals.

SIGTERM (what `systemctl stop` sends) or SIGINT (Ctrl-C) to the server mid-session closes the
run as `aborted` ("stopped by the operator") with its steps, and the server exits 1. A server
killed with SIGKILL cannot close anything: the next `hcsf serve` finds the run without a
runner and marks it `interrupted` at once, with no request needed, and the participant's page
then offers the questionnaire's tablet link and the next session.
"""

from __future__ import annotations

import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import httpx
import pytest
from websockets.sync.client import connect

from tests.web import test_serve
from tests.web.conftest import PASSWORD, TIMEOUT_S, csrf_of, free_port, log_in
from tests.web.test_serve import hcsf, start, stop, wait_for

pytestmark = pytest.mark.slow
env = test_serve.env  # the same fixture: the environment of a real `hcsf` on a fresh database

PREPARE_S = 180.0
"""The first start loads torch, the monitor and the simulator's kernels: slow on a busy machine."""


def _lab(env: dict[str, str]) -> None:
    """An experimenter account and P001, registered and assigned."""
    for args, stdin in ((("user", "add", "alice", "--password-stdin"), PASSWORD + "\n"),
                        (("participant", "add", "P001", "--skill", "3"), ""),
                        (("assign", "P001"), "")):  # fmt: skip
        done = hcsf(env, *args, stdin=stdin)
        assert done.returncode == 0, done.stderr


def _db(env: dict[str, str]) -> Path:
    return Path(env["HCSF_DATABASE_URL"].removeprefix("sqlite:///"))


def _query(db: Path, sql: str) -> list[tuple]:
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as conn:
        return conn.execute(sql).fetchall()


def _start_session(port: int) -> str:
    """Log in and start P001's session 1 with a synthetic driver; the login's cookie."""
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=TIMEOUT_S) as client:
        assert log_in(client).status_code == 303
        started = client.post("/participants/P001/sessions/1/start",
                              data={"csrf": csrf_of(client), "driver": "synthetic", "skill": "3"})  # fmt: skip
        assert started.status_code == 303, started.text
        return client.cookies["hcsf_login"]


def _until_steps(db: Path, process: subprocess.Popen, steps: int) -> None:
    deadline = time.monotonic() + PREPARE_S
    while time.monotonic() < deadline:
        assert process.poll() is None, process.stdout.read()
        if _query(db, "SELECT count(*) FROM step")[0][0] >= steps:
            return
        time.sleep(0.2)
    raise AssertionError(f"the session did not record {steps} steps in {PREPARE_S:.0f} s")


@pytest.mark.parametrize(("sig", "name"), [(signal.SIGTERM, "SIGTERM"), (signal.SIGINT, "Ctrl-C")])
def test_a_signal_to_the_server_mid_session_closes_the_run_aborted_with_its_data(env, sig, name):
    _lab(env)
    db, port = _db(env), free_port()
    server = start(env, "--port", str(port))
    try:
        wait_for(f"http://127.0.0.1:{port}/login", server)
        cookie = _start_session(port)
        with connect(f"ws://127.0.0.1:{port}/live/ws", open_timeout=TIMEOUT_S,
                     additional_headers={"Cookie": f"hcsf_login={cookie}"}):  # fmt: skip
            _until_steps(db, server, 60)  # the live page watching, as it would be
            server.send_signal(sig)
            out, _ = server.communicate(timeout=60)
    finally:
        if server.poll() is None:
            server.kill()
    assert server.returncode == 1, out
    [(status, driven)] = _query(db, "SELECT status, duration_s FROM session_run")
    steps = [s for (s,) in _query(db, "SELECT step FROM step ORDER BY step")]
    assert status == "aborted" and len(steps) >= 60
    assert steps == list(range(len(steps)))  # every tick recorded before the stop is kept
    assert driven == pytest.approx(len(steps) / 30)
    reason = f"stopped by the operator ({name}): the server was shut down"
    assert f"session 1 of P001 (unassisted) aborted: {driven:.1f} s, {len(steps)} steps kept" in out
    assert reason in out
    [(detail,)] = _query(db, "SELECT detail FROM audit_log WHERE action = 'session_stop'")
    assert reason in detail


def test_a_server_stopped_without_a_session_exits_0(env):
    port = free_port()
    server = start(env, "--port", str(port))
    wait_for(f"http://127.0.0.1:{port}/login", server)
    stop(server)
    assert server.returncode == 0


def test_after_a_killed_server_the_next_one_marks_its_run_interrupted_at_once(env):
    """SIGKILL mid-session, then a restart: the run reads `interrupted` within seconds, before
    any request; the participant's page shows it, its driven time, its tablet link and the
    next session's Start."""
    _lab(env)
    db, port = _db(env), free_port()
    server = start(env, "--port", str(port))
    try:
        wait_for(f"http://127.0.0.1:{port}/login", server)
        _start_session(port)
        _until_steps(db, server, 60)
    finally:
        server.kill()
        server.communicate(timeout=30)
    assert _query(db, "SELECT status FROM session_run") == [("running",)]
    kept = _query(db, "SELECT count(*) FROM step")[0][0]

    restarted_at = time.monotonic()
    again = start(env, "--port", str(port))
    try:
        while _query(db, "SELECT status FROM session_run") == [("running",)]:
            assert time.monotonic() - restarted_at < 30 and again.poll() is None
            time.sleep(0.1)
        found_s = time.monotonic() - restarted_at
        assert found_s <= 10
        [(status, driven)] = _query(db, "SELECT status, duration_s FROM session_run")
        assert status == "interrupted" and driven == pytest.approx(kept / 30)
        [(actor, detail)] = _query(
            db, "SELECT actor, detail FROM audit_log WHERE action = 'session_stop'"
        )
        assert actor == "hcsf serve" and "its run lock was free" in detail

        wait_for(f"http://127.0.0.1:{port}/login", again)
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=TIMEOUT_S) as client:
            log_in(client)
            page = client.get("/participants/P001").text
        row = page[page.index("<td>1</td>") : page.index("<td>2</td>")]
        assert "<td>interrupted</td>" in row and f"<td>{kept / 30:.0f} s</td>" in row
        assert 'action="/participants/P001/tablet/1"' in row  # its questionnaire's tablet link
        assert 'action="/participants/P001/sessions/2/start"' in page  # and the next session
    finally:
        out = stop(again)
    assert "session run 1 had no runner any more: marked interrupted" in out

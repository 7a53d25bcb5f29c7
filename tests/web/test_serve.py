"""`hcsf serve` and `hcsf user` as real processes, the way a lab runs them."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.web.conftest import PASSWORD, TIMEOUT_S, free_port, log_in

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def env(db_url: str) -> dict[str, str]:
    paths = [str(ROOT / "platform"), str(ROOT / "analysis"), os.environ.get("PYTHONPATH", "")]
    return {**os.environ, "HCSF_DATABASE_URL": db_url, "HCSF_OPERATOR": "tester",
            "PYTHONPATH": os.pathsep.join(p for p in paths if p), "PYTHONUNBUFFERED": "1"}  # fmt: skip


def hcsf(env: dict[str, str], *args: str, stdin: str = "") -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hcsf.cli", *args], env=env, input=stdin,
                          capture_output=True, text=True, timeout=60)  # fmt: skip


def start(env: dict[str, str], *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hcsf.cli", "serve", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip


def wait_for(url: str, process: subprocess.Popen, seconds: float = 30) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        assert process.poll() is None, process.stdout.read()
        try:
            httpx.get(url, timeout=1)
            return
        except httpx.TransportError:
            time.sleep(0.1)
    raise AssertionError(f"{url} did not answer within {seconds} s")


def stop(process: subprocess.Popen) -> str:
    process.terminate()
    out, _ = process.communicate(timeout=20)
    return out


def test_serving_the_lab_network_is_refused_until_an_account_exists(env):
    refused = hcsf(env, "serve", "--host", "0.0.0.0", "--port", str(free_port()))
    assert refused.returncode == 2
    assert (
        "warning: --host 0.0.0.0 serves the dashboard and the tablet to the whole network"
        in refused.stderr
    )
    assert (
        "error: refusing to serve on 0.0.0.0 before an experimenter account exists"
        in refused.stderr
    )
    added = hcsf(
        env, "user", "add", "alice", "--name", "Alice A.", "--password-stdin", stdin=PASSWORD + "\n"
    )
    assert added.returncode == 0 and "added experimenter alice" in added.stdout
    port = free_port()
    process = start(env, "--host", "0.0.0.0", "--port", str(port))
    try:
        wait_for(f"http://127.0.0.1:{port}/login", process)
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=TIMEOUT_S) as client:
            assert log_in(client).status_code == 303
    finally:
        out = stop(process)
    assert "warning: --host 0.0.0.0" in out and "set-up" not in out


def test_a_database_without_accounts_prints_a_one_time_set_up_link(env):
    port = free_port()
    process = start(env, "--port", str(port))
    try:
        wait_for(f"http://127.0.0.1:{port}/login", process)
        line = process.stdout.readline()
        link = re.search(r"create the first one at (http://127\.0\.0\.1:\d+/setup/\S+)", line)
        assert link, line
        assert httpx.get(link.group(1)).status_code == 200
        assert httpx.get(link.group(1) + "x").status_code == 404
    finally:
        stop(process)


def test_a_port_in_use_is_one_line(env):
    import socket

    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        refused = hcsf(env, "serve", "--port", str(port))
    assert refused.returncode == 2
    assert refused.stderr == f"error: cannot listen on 127.0.0.1:{port}: Address already in use\n"


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (("--rig", "gokart"), "--rig must be one of embedded, assetto-corsa, got 'gokart'"),
        (("--input", "joystick"), "--input must be wheel or wheel:NAME, got 'joystick'"),
        (("--demo", "--rig", "assetto-corsa"), "--demo serves the embedded rig: leave out --rig"),
    ],
)
def test_a_bad_rig_or_input_is_one_line_before_serving(env, args, line):
    refused = hcsf(env, "serve", "--port", str(free_port()), *args)
    assert refused.returncode == 2 and refused.stdout == ""
    assert refused.stderr.startswith(f"error: {line}") and refused.stderr.count("\n") == 1


def test_user_add_list_disable(env):
    assert hcsf(env, "user", "add", "bob", "--password-stdin", stdin=PASSWORD).returncode == 0
    short = hcsf(env, "user", "add", "carol", "--password-stdin", stdin="short\n")
    assert (
        short.returncode == 2 and short.stderr == "error: a password needs at least 10 characters\n"
    )
    bad = hcsf(env, "user", "add", "Bob Smith", "--password-stdin", stdin=PASSWORD)
    assert bad.returncode == 2 and "username 'Bob Smith' is not valid" in bad.stderr
    twice = hcsf(env, "user", "add", "bob", "--password-stdin", stdin=PASSWORD)
    assert twice.returncode == 2 and "experimenter 'bob' already exists" in twice.stderr
    assert hcsf(env, "user", "disable", "bob").stdout == "disabled experimenter bob\n"
    listed = hcsf(env, "user", "list").stdout.splitlines()
    assert listed[1].split()[:2] == ["bob", "disabled"] and listed[-1] == "1 experimenters"
    again = hcsf(env, "user", "disable", "bob")
    assert again.returncode == 2 and "already disabled" in again.stderr
    # a disabled account alone does not open the lab network
    refused = hcsf(env, "serve", "--host", "0.0.0.0", "--port", str(free_port()))
    assert refused.returncode == 2 and "before an experimenter account exists" in refused.stderr
    log = hcsf(env, "audit", "log").stdout
    assert "experimenter_added" in log and "experimenter_disabled" in log


def test_the_server_parses_http_with_the_compiled_parser() -> None:
    # httptools (a dependency) is what uvicorn picks when it is installed; the pure-Python
    # h11 parser would cost the tablets' p99 its goal (docs/benchmarks.md).
    from uvicorn.config import Config

    async def app(scope, receive, send) -> None: ...

    config = Config(app=app)
    config.load()
    assert config.http_protocol_class.__name__ == "HttpToolsProtocol"

"""`hcsf serve --demo` as a real process: a small simulated study on a database of its own,
analysed, served on loopback with a demo login, every page holding real data."""

from __future__ import annotations

import re
import subprocess
import time
from pathlib import Path

import httpx
import pytest
from sqlalchemy import func, select

from hcsf.store.db import make_engine, read_only
from hcsf.store.models import Participant
from tests.web.conftest import TIMEOUT_S, free_port, log_in
from tests.web.test_serve import env, start, stop, wait_for  # noqa: F401 - the fixture

SIMULATED = 3  # participants (make run simulates 12); sessions of 1.5, 3 and 1.5 s
STARTUP_S = 600.0
"""Simulating, exporting and analysing, then the server: minutes on a busy machine."""


def _read_until_login(process: subprocess.Popen) -> list[str]:
    """The demo's printed lines up to the login it names (the server then runs)."""
    lines, deadline = [], time.monotonic() + STARTUP_S
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            raise AssertionError("serve --demo ended early:\n" + "".join(lines))
        lines.append(line)
        if "log in as" in line:
            return lines
    raise AssertionError("serve --demo printed no login:\n" + "".join(lines))


@pytest.mark.slow
def test_serve_demo_comes_up_on_loopback_with_real_data(env, db_url, tmp_path: Path):  # noqa: F811
    env["HCSF_DATA_DIR"] = str(tmp_path / "data")
    port = free_port()
    process = start(env, "--demo", "--participants", str(SIMULATED), "--minutes-scale", "0.005",
                    "--workers", "1", "--port", str(port))  # fmt: skip
    try:
        lines = _read_until_login(process)
        text = "".join(lines)
        found = re.search(r"open (http://127\.0\.0\.1:\d+)/login and log in as (\S+) with the "
                          r"password (\S+)", text)  # fmt: skip
        assert found, text
        base, username, password = found.groups()
        assert base == f"http://127.0.0.1:{port}"
        report = Path(re.search(r"analysis report (\S+index\.html)", text).group(1))
        assert report.is_file() and report.is_relative_to(tmp_path / "data" / "demo")
        wait_for(base + "/login", process, 120)  # the line comes just before uvicorn listens
        with httpx.Client(base_url=base, timeout=TIMEOUT_S) as client:
            assert log_in(client, username, password).status_code == 303
            overview = client.get("/").text
            assert re.search(r"Participants registered</th><td>5<", overview)  # 3 + 2 waiting
            assert re.search(r"Sessions completed</th><td>9<", overview)
            done = client.get("/participants/P001").text
            assert done.count("completed") == 3 and "8 / 8 ✓" in done
            waiting = client.get("/participants/P004").text
            assert "Start session 1" in waiting
            assert "P001" in client.get("/participants").text
            assert "experimenter_added" in client.get("/audit").text
            made = client.get("/report").text  # the demo's report is the current data's
            assert 'id="report-ready"' in made and "Make the report" not in made
            state = re.search(r'href="/report/([0-9a-f]{16})/index\.html"', made).group(1)
            assert (report.parent.name, report.parent.parent.name) == (state, "reports")
            opened = client.get(f"/report/{state}/index.html")
            assert opened.status_code == 200 and "text/html" in opened.headers["content-type"]
    finally:
        output = stop(process)
    assert "Traceback" not in output, output
    with read_only(make_engine(db_url)) as s:  # the lab's own database is left alone
        assert s.scalar(select(func.count()).select_from(Participant)) == 0

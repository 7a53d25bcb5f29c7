"""The report page: `hcsf analyze` of the current data, made on request in a worker, cached
by the data's state, its files served only from inside its folder."""

from __future__ import annotations

import random
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from hcsf.context import settings_from
from hcsf.store.accounts import add_experimenter
from hcsf.store.db import make_engine, transaction
from hcsf.store.models import Study
from hcsf.store.sessions import record_answers
from tests.web.conftest import PASSWORD, TIMEOUT_S, csrf_of, log_in, serve
from tests.web.test_tablet import PROTOCOL, _items, drive, registered


@pytest.fixture
def server(db_url: str, tmp_path: Path, monkeypatch) -> Iterator:
    """The app with its reports under tmp_path (HCSF_DATA_DIR), one account `alice`."""
    monkeypatch.setenv("HCSF_DATA_DIR", str(tmp_path / "data"))
    engine = make_engine(db_url)
    with transaction(engine) as s:
        add_experimenter(s, "alice", PASSWORD, "tester", "Alice A.")
    engine.dispose()
    assert settings_from().data_dir == tmp_path / "data"
    for running in serve(db_url):
        running.reports = tmp_path / "data" / "reports"
        yield running


def _made(client: httpx.Client, timeout_s: float = 300) -> str:
    """The report page once no analysis is running."""
    deadline = time.monotonic() + timeout_s
    while "report-running" in (page := client.get("/report").text):
        assert time.monotonic() < deadline, "the analysis did not finish"
        time.sleep(0.5)
    return page


def _state(page: str) -> str:
    return page.split('<code id="report-state">')[1].split("</code>")[0]


@pytest.mark.slow
def test_the_report_of_the_current_data_is_made_once_and_served_from_its_folder(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        empty = client.post("/report", data={"csrf": csrf_of(client, "/report")})
        assert empty.status_code == 303
        failed = _made(client)
        assert 'id="report-error"' in failed, failed  # an empty study: its one-line reason
        rng = random.Random(3)
        codes = [f"P{k:03d}" for k in range(1, 10)]
        for code in codes:
            registered(client, code)
        for code in codes:
            for number in (1, 2, 3):
                drive(server, code, number)
                with transaction(server.engine) as s:
                    study = s.get(Study, PROTOCOL.study.id)
                    ratings = {i: rng.randint(1, 5) for i in _items(number)}
                    record_answers(s, PROTOCOL, study, code, number, ratings)
        before = client.get("/report").text
        state = _state(before)
        assert 'id="report-ready"' not in before
        client.post("/report", data={"csrf": csrf_of(client, "/report")})
        page = _made(client)
        assert 'id="report-ready"' in page, page
        index = client.get(f"/report/{state}/index.html")
        assert index.status_code == 200 and "Analysis of" in index.text
        assert "'unsafe-inline'" in index.headers["content-security-policy"]
        kept = server.reports / f"{state}.export"  # the export it analysed, beside it
        origin = client.get(f"/report/{state}/stats.json").json()["provenance"]
        assert origin["export"] == str(kept.resolve()) and (kept / "sessions.csv").is_file()
        assert origin["source"].startswith("study database ") and "deleted" not in origin["source"]
        made = server.reports / state / "index.html"
        stamp = made.stat().st_mtime_ns
        client.post("/report", data={"csrf": csrf_of(client, "/report")})  # nothing changed
        again = client.get("/report").text
        assert 'id="report-ready"' in again  # at once: no new analysis
        assert "Make the report" not in again  # and nothing offered to make again
        assert made.stat().st_mtime_ns == stamp
        for bad in ("../../study.sqlite", "%2e%2e/%2e%2e/study.sqlite", "/etc/passwd"):
            assert client.get(f"/report/{state}/{bad}").status_code == 404
        assert client.get("/report/not-a-state/index.html").status_code == 404
        with transaction(server.engine) as s:  # new data: a new state, the old report kept
            from hcsf.store.participants import add_participant

            add_participant(s, PROTOCOL.study.id, "P100", 3, "tester")
        after = client.get("/report").text
        assert _state(after) != state and "The last report made, of older data" in after
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as anonymous:
        assert anonymous.get(f"/report/{state}/index.html").status_code == 303  # login first

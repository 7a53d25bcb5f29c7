"""The web app refuses a protocol other than the study's pin (409, page and JSON), against a
real uvicorn server on a real SQLite file, with the pin changed through the real CLI."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import httpx
from sqlalchemy import select

from hcsf.context import settings_from
from hcsf.protocol import fingerprint, load_protocol, packaged_protocol_dir
from hcsf.store.accounts import add_experimenter
from hcsf.store.db import make_engine, read_only, transaction
from hcsf.store.models import Participant, Study
from hcsf.web.app import create_app
from hcsf.web.deps import PIN_CHECK_S
from tests.web.conftest import PASSWORD, TIMEOUT_S, csrf_of, log_in, uvicorn_thread


def lab_protocol(folder: Path, title: str | None = None) -> Path:
    """A copy of the packaged protocol whose session 2 lasts 12 minutes (its title prefixed)."""
    shutil.copytree(packaged_protocol_dir(), folder)
    toml = folder / "protocol.toml"
    text = toml.read_text().replace("duration_min = 10", "duration_min = 12", 1)
    if title is not None:
        text = text.replace('title = "', f'title = "{title}: ', 1)
    toml.write_text(text)
    return folder


def register(client: httpx.Client, code: str, csrf: str | None = None) -> httpx.Response:
    data = {"code": code, "skill": "3", "csrf": csrf or csrf_of(client)}
    return client.post("/participants", data=data)


def codes(engine) -> list[str]:
    with read_only(engine) as s:
        return sorted(s.scalars(select(Participant.code)))


def test_a_protocol_adopted_while_serving_makes_every_write_a_409_that_stores_nothing(
    server, db_url, run_cli, tmp_path, monkeypatch
):
    lab = lab_protocol(tmp_path / "lab")
    monkeypatch.setenv("HCSF_DATABASE_URL", db_url)
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        csrf = csrf_of(client)
        assert register(client, "P001", csrf).status_code == 303
        assert run_cli("--operator", "bob", "protocol", "adopt", lab, "--yes")[0] == 0
        # this server was started on the packaged folder: every request now refuses it
        pinned = f"pinned to protocol {fingerprint(load_protocol(lab).sha256())}"
        page = register(client, "P002", csrf)
        assert page.status_code == 409
        assert pinned in page.text and "hcsf protocol adopt" in page.text
        api = client.post("/api/v1/participants/P001/tablet-links/1",
                          headers={"X-CSRF-Token": csrf})  # fmt: skip
        assert api.status_code == 409 and pinned in api.json()["detail"]
        time.sleep(PIN_CHECK_S)  # the next read checks the pin too: no page serves it stale
        overview = client.get("/")
        assert overview.status_code == 409 and pinned in overview.text
    assert codes(server.engine) == ["P001"]


def test_a_server_that_follows_the_pin_serves_a_protocol_adopted_while_it_runs(
    db_url, run_cli, tmp_path, monkeypatch
):
    monkeypatch.setenv("HCSF_DATABASE_URL", db_url)
    assert run_cli("--operator", "t", "participant", "add", "P001", "--skill", "2")[0] == 0
    engine = make_engine(db_url)
    with transaction(engine) as s:
        add_experimenter(s, "alice", PASSWORD, "tester", "Alice A.")
    lab = lab_protocol(tmp_path / "lab", title="Lab copy")
    app = create_app(settings_from(database_url=db_url))  # no folder: the study's pinned copy
    with (
        uvicorn_thread(app) as port,
        httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=TIMEOUT_S) as client,
    ):
        log_in(client)
        assert "Safety with Agency" in client.get("/").text
        assert run_cli("--operator", "bob", "protocol", "adopt", lab, "--yes")[0] == 0
        time.sleep(PIN_CHECK_S)
        page = client.get("/")
        assert page.status_code == 200 and "Lab copy: Safety with Agency" in page.text
        assert register(client, "P002").status_code == 303
    assert codes(engine) == ["P001", "P002"]
    engine.dispose()


def test_a_server_on_a_folder_other_than_the_pin_answers_409_on_pages_and_the_api(
    db_url, run_cli, tmp_path, monkeypatch
):
    monkeypatch.setenv("HCSF_DATABASE_URL", db_url)
    assert run_cli("--operator", "t", "participant", "add", "P001", "--skill", "2")[0] == 0
    engine = make_engine(db_url)
    with transaction(engine) as s:
        add_experimenter(s, "alice", PASSWORD, "tester", "Alice A.")
    lab = lab_protocol(tmp_path / "lab")
    app = create_app(settings_from(database_url=db_url, protocol_dir=lab))
    with (
        uvicorn_thread(app) as port,
        httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=TIMEOUT_S) as client,
    ):
        assert log_in(client).status_code == 303
        for path in ("/", "/api/v1/study"):
            refused = client.get(path)
            assert refused.status_code == 409, path
            assert f"(from {lab.resolve()}) was loaded" in refused.text
        assert refused.json()["detail"].startswith("study 'hcsf-racing' (1 participants)")
    with read_only(engine) as s:
        assert s.get(Study, "hcsf-racing").protocol_source == "packaged"
    assert codes(engine) == ["P001"]
    engine.dispose()

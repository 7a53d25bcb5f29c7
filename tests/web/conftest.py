"""A real uvicorn server on a loopback port, in a thread, over a real migrated SQLite file."""

from __future__ import annotations

import contextlib
import re
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
import uvicorn
from sqlalchemy import Engine

from hcsf.context import settings_from
from hcsf.protocol import packaged_protocol_dir
from hcsf.store import migrate
from hcsf.store.accounts import add_experimenter
from hcsf.store.db import make_engine, transaction
from hcsf.web.app import create_app
from hcsf.web.live import LiveOptions
from hcsf.web.security import SetupLink

PASSWORD = "correct horse battery"
TIMEOUT_S = 60.0
"""A page's first request may import scipy or pandas: slow on a loaded machine, never hung."""


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


@dataclass
class Server:
    """A running app: its base URL, database engine and set-up link."""

    url: str
    engine: Engine
    setup: SetupLink | None
    port: int


def serve(
    db_url: str,
    host: str = "127.0.0.1",
    setup: SetupLink | None = None,
    live: LiveOptions | None = None,
    protocol_dir: Path | None = None,
) -> Iterator[Server]:
    """Run create_app under uvicorn in a thread until the caller is done (on the packaged
    protocol unless ``protocol_dir`` names a lab's own)."""
    settings = settings_from(database_url=db_url,
                             protocol_dir=protocol_dir or packaged_protocol_dir())  # fmt: skip
    app = create_app(settings, setup, live)
    engine = make_engine(db_url)
    try:
        with uvicorn_thread(app, host) as port:
            yield Server(f"http://127.0.0.1:{port}", engine, setup, port)
    finally:
        engine.dispose()


@contextlib.contextmanager
def uvicorn_thread(app: object, host: str = "127.0.0.1", stop_s: float = 30.0) -> Iterator[int]:
    """Serve ``app`` with uvicorn in a thread on a free port (yielded) until the block ends;
    the stop waits up to ``stop_s`` (a live session still running is aborted and stored first)."""
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.02)
    try:
        yield port
    finally:
        server.should_exit = True
        thread.join(stop_s)


@pytest.fixture
def db_url(tmp_path: Path) -> str:
    """A study database migrated to the newest revision."""
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    migrate.upgrade(make_engine(url))
    return url


@pytest.fixture
def server(db_url: str) -> Iterator[Server]:
    """The app with one experimenter account, `alice`."""
    engine = make_engine(db_url)
    with transaction(engine) as s:
        add_experimenter(s, "alice", PASSWORD, "tester", "Alice A.")
    engine.dispose()
    yield from serve(db_url)


@pytest.fixture
def fresh_server(db_url: str) -> Iterator[Server]:
    """The app on a database without accounts, with the one-time set-up link."""
    yield from serve(db_url, setup=SetupLink())


def hidden(page: str, name: str) -> str:
    """The value of the hidden form field `name` on an HTML page."""
    found = re.search(rf'name="{name}" value="([^"]*)"', page)
    assert found, f"no hidden field {name!r} on the page"
    return found.group(1)


def log_in(
    client: httpx.Client, username: str = "alice", password: str = PASSWORD
) -> httpx.Response:
    """Open the login page (its form token) and post the form."""
    page = client.get("/login")
    return client.post(
        "/login",
        data={
            "username": username,
            "password": password,
            "form_token": hidden(page.text, "form_token"),
        },
    )


def csrf_of(client: httpx.Client, path: str = "/") -> str:
    """The logged-in page's CSRF token."""
    return hidden(client.get(path).text, "csrf")

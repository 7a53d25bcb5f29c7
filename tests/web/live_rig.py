"""A served rig for the drive view's tests: a real uvicorn server on loopback over a real
migrated SQLite file, with the live host in ``app.state.live``, participants assigned, and a
TCP relay that can fall silent (a dropped network, as the drive view's WebSocket sees it)."""

from __future__ import annotations

import contextlib
import shutil
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import Engine, select

from hcsf.context import settings_from
from hcsf.protocol import packaged_protocol_dir
from hcsf.store import migrate
from hcsf.store.accounts import add_experimenter
from hcsf.store.db import make_engine, read_only, transaction
from hcsf.store.participants import add_participant
from hcsf.store.session_models import SessionRun, Step
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import override
from hcsf.web.app import create_app
from hcsf.web.live import LiveHost, LiveOptions
from tests.web.conftest import PASSWORD, uvicorn_thread


@dataclass
class ServedRig:
    """The app's URL, its database, live host and data folder (where the calibration lives)."""

    url: str
    engine: Engine
    host: LiveHost
    data_dir: Path
    port: int
    app: object


def intervening_protocol(folder: Path) -> Path:
    """The packaged protocol, with LRSF made to intervene at every tick (a threshold no V(x)
    reaches) and the assigned condition driven in session 1 (a test need not drive two)."""
    shutil.copytree(packaged_protocol_dir(), folder)
    toml = folder / "protocol.toml"
    text = toml.read_text(encoding="utf-8").replace("threshold = 0.0", "threshold = 1000000.0")
    first = 'number = 1\nduration_min = 5\ncondition = "unassisted"'
    assert first in text
    toml.write_text(text.replace(first, first.replace("unassisted", "assigned")), "utf-8")
    return folder


def serve_rig(
    folder: Path,
    participants: dict[str, str],
    *,
    protocol_dir: Path | None = None,
    options: LiveOptions | None = None,
    env: Callable[[str, str], None],
    warm_up: bool = False,
) -> Iterator[ServedRig]:
    """Serve the app with a live host over a fresh study in ``folder``; ``participants`` maps
    codes to their group (assigned by override). ``env`` sets an environment variable (a
    MonkeyPatch's setenv): the data folder is ``folder / "data"``. ``warm_up`` warms the host
    up before serving, as ``hcsf serve --demo`` does (``LiveHost.warm_up``), and waits for it."""
    data_dir = folder / "data"
    env("HCSF_DATA_DIR", str(data_dir))
    url = f"sqlite:///{folder / 'study.sqlite'}"
    settings = settings_from(database_url=url, protocol_dir=protocol_dir or packaged_protocol_dir())
    assert settings.data_dir == data_dir
    app = create_app(settings)
    ctx = app.state.context
    migrate.upgrade(ctx.engine)
    with transaction(ctx.engine) as s:
        add_experimenter(s, "alice", PASSWORD, "tester", "Alice A.")
        study = ensure_study(s, ctx.protocol, "tester")
        for code, group in participants.items():
            add_participant(s, study.id, code, 3, "tester")
            override(s, ctx.protocol, study, code, group, "drive view test", "tester")
    host = LiveHost(ctx, options or LiveOptions(minutes_scale=0.03, countdown_s=2.0, seed=5))
    app.state.live = host
    if warm_up:
        host.warm_up().join()
    engine = make_engine(url)
    try:
        with uvicorn_thread(app, stop_s=10.0) as port:
            try:
                yield ServedRig(f"http://127.0.0.1:{port}", engine, host, data_dir, port, app)
            finally:
                host.close()
    finally:
        engine.dispose()


def until(
    predicate: Callable[[], object], timeout: float = 120.0, what: str | Callable[[], str] = ""
) -> object:
    """Poll ``predicate`` until it is truthy (the first session start loads torch: slow);
    ``what`` (or what it returns, when it is callable) says what was awaited."""
    deadline = time.monotonic() + timeout
    while not (value := predicate()):
        if time.monotonic() > deadline:
            said = what() if callable(what) else what
            raise AssertionError(f"timed out after {timeout:g} s waiting for {said or predicate}")
        time.sleep(0.05)
    return value


def recorded_steps(engine: Engine, code_run_id: int) -> list[Step]:
    """Every recorded step of a run, in order."""
    with read_only(engine) as s:
        return list(
            s.scalars(select(Step).where(Step.session_run_id == code_run_id).order_by(Step.step))
        )


def run_of(engine: Engine, run_id: int) -> SessionRun:
    with read_only(engine) as s:
        return s.get(SessionRun, run_id)


class Relay:
    """A TCP relay on loopback to ``port``; ``fall_silent()`` stops carrying bytes on every
    open connection without closing it (a dropped network: neither end is told), while new
    connections are carried again."""

    def __init__(self, port: int) -> None:
        self.target = port
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self._generation = 0
        self._sockets: list[socket.socket] = []
        self._lock = threading.Lock()
        threading.Thread(target=self._accept, daemon=True).start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def fall_silent(self) -> None:
        with self._lock:
            self._generation += 1

    def close(self) -> None:
        self.listener.close()
        with self._lock:
            for s in self._sockets:
                s.close()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self.listener.accept()
            except OSError:
                return
            upstream = socket.create_connection(("127.0.0.1", self.target))
            with self._lock:
                generation = self._generation
                self._sockets += [client, upstream]
            for a, b in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pump, args=(a, b, generation), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket, generation: int) -> None:
        while True:
            try:
                data = src.recv(65536)
            except OSError:
                return
            if not data:
                with contextlib.suppress(OSError):
                    dst.shutdown(socket.SHUT_WR)
                return
            if self._generation != generation:
                continue  # silent: the bytes are lost, the connection stays open
            try:
                dst.sendall(data)
            except OSError:
                return

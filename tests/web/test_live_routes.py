"""The live session from the dashboard, against a real uvicorn server over a real SQLite file:
start a participant's next session with a synthetic driver, watch its telemetry arrive over the
WebSocket, pause, resume and abort it, find its steps in the database; and who is refused."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator

import httpx
import pytest
from sqlalchemy import func, select
from websockets.exceptions import InvalidStatus
from websockets.sync.client import ClientConnection, connect

from hcsf.protocol import duration_words, load_protocol, packaged_protocol_dir
from hcsf.store.accounts import add_experimenter
from hcsf.store.db import make_engine, read_only, transaction
from hcsf.store.models import AuditLog
from hcsf.store.participants import add_participant
from hcsf.store.session_models import SessionRun, Step
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import override
from hcsf.web.live import LiveOptions
from tests.web.conftest import PASSWORD, TIMEOUT_S, Server, csrf_of, log_in, serve

SCALE = 1.0
"""Sessions of the protocol's length: each test aborts its session once it has seen enough (a
short one could end while a busy machine still loads the page)."""
PREPARE_S = 120.0
"""The first start loads torch, the monitor and the simulator's kernels: slow on a busy machine."""


@pytest.fixture
def live_server(db_url: str) -> Iterator[Server]:
    """The app with `alice`, P001 (HCSF) and P002 (LRSF), no countdown."""
    engine = make_engine(db_url)
    protocol = load_protocol(packaged_protocol_dir())
    with transaction(engine) as s:
        add_experimenter(s, "alice", PASSWORD, "tester", "Alice A.")
        study = ensure_study(s, protocol, "t")
        for code, arm in (("P001", "hcsf"), ("P002", "lrsf")):
            add_participant(s, study.id, code, 3, "t")
            override(s, protocol, study, code, arm, "test fixture", "t")
    engine.dispose()
    yield from serve(db_url, live=LiveOptions(minutes_scale=SCALE, countdown_s=0.0, seed=5))


def _ws(server: Server, client: httpx.Client | None, origin: str | None = None) -> ClientConnection:
    headers = {}
    if client is not None:
        headers["Cookie"] = f"hcsf_login={client.cookies['hcsf_login']}"
    if origin is not None:
        headers["Origin"] = origin
    return connect(f"ws://127.0.0.1:{server.port}/live/ws", additional_headers=headers,
                   open_timeout=TIMEOUT_S)  # fmt: skip


def _messages(ws: ClientConnection, seconds: float) -> list[dict]:
    """Every message received for `seconds`, each with its arrival time."""
    out, end = [], time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        try:
            message = json.loads(ws.recv(timeout=left))
        except TimeoutError:
            break
        message["received"] = time.time()
        out.append(message)
    return out


def _until_status(ws: ClientConnection, status: str, timeout: float = PREPARE_S) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        message = json.loads(ws.recv(timeout=end - time.monotonic()))
        if message["state"] and message["state"]["status"] == status:
            return message
    raise AssertionError(f"the session never became {status}")


def test_a_session_started_from_the_dashboard_streams_and_is_recorded(live_server):
    with httpx.Client(base_url=live_server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        page = client.get("/participants/P001").text
        assert 'action="/participants/P001/sessions/1/start"' in page
        started = client.post("/participants/P001/sessions/1/start",
                              data={"csrf": csrf_of(client), "driver": "synthetic", "skill": "3"})  # fmt: skip
        assert started.status_code == 303 and started.headers["location"] == "/live"
        live_page = client.get("/live").text
        assert "P001" in live_page and 'src="/vendor/plotly.min.js"' in live_page
        assert 'id="form-abort"' in live_page and "Briefing: You will drive" in live_page
        seconds = duration_words(
            load_protocol(packaged_protocol_dir()).session(1).duration_s * SCALE
        )
        assert f"Briefing: You will drive for {seconds}." in live_page  # its real length
        assert "Unassisted ·" in live_page and "<code>unassisted</code>" not in live_page
        assert "watch it live" in client.get("/participants/P001").text

        with _ws(live_server, client) as ws:
            _until_status(ws, "running")
            watched = _messages(ws, 3.0)
            with_frames = [m for m in watched if m["frames"]]
            assert len(with_frames) / 3.0 >= 10  # updates per second at the client
            frames = [f for m in with_frames for f in m["frames"]]
            steps = [f["step"] for f in frames]
            assert steps == sorted(set(steps)) and steps[-1] - steps[0] + 1 == len(
                steps
            )  # none lost
            assert all(f["speed"] is not None and f["value"] is not None for f in frames)
            lags = sorted(m["received"] - m["frames"][-1]["wall_time"] for m in with_frames)
            assert lags[len(lags) // 2] < 0.2  # the median lag

            paused = client.post("/live/pause", data={"csrf": csrf_of(client, "/live")})
            assert paused.status_code == 303
            _until_status(ws, "paused", 10)
            _messages(ws, 0.3)  # the tick in progress
            held = _messages(ws, 0.8)
            assert held and all(m["frames"] == [] for m in held)  # no tick while paused
            assert held[-1]["state"]["message"] == "paused by alice"

            client.post("/live/resume", data={"csrf": csrf_of(client, "/live")})
            _until_status(ws, "running", 10)
            assert any(m["frames"] for m in _messages(ws, 0.5))

            client.post(
                "/live/abort", data={"csrf": csrf_of(client, "/live"), "reason": "test over"}
            )
            ended = _until_status(ws, "aborted", 30)
        assert ended["state"]["message"] == "test over" and ended["state"]["steps"] > 0
        run_id, steps_recorded = ended["state"]["run_id"], ended["state"]["steps"]
        assert f"run {run_id}: {steps_recorded} steps" in client.get("/live").text
    with read_only(live_server.engine) as s:
        run = s.get(SessionRun, run_id)
        stored = s.scalar(select(func.count()).where(Step.session_run_id == run_id))
        actions = s.scalars(select(AuditLog.action).where(AuditLog.actor == "alice")).all()
    assert (run.status, run.session, stored) == ("aborted", 1, steps_recorded)
    assert {"live_session_start", "session_paused", "session_resumed",
            "session_abort_requested"} <= set(actions)  # fmt: skip


def test_every_live_route_and_the_websocket_refuse_without_a_login(live_server):
    with httpx.Client(base_url=live_server.url, timeout=TIMEOUT_S) as anonymous:
        assert anonymous.get("/live").headers["location"] == "/login"
        for path in ("/participants/P001/sessions/1/start", "/live/pause", "/live/resume",
                     "/live/abort"):  # fmt: skip
            refused = anonymous.post(path, data={"csrf": "x", "driver": "synthetic"})
            assert (refused.status_code, refused.headers["location"]) == (303, "/login")
    with pytest.raises(InvalidStatus) as no_cookie:
        _ws(live_server, None)
    assert no_cookie.value.response.status_code == 403
    with httpx.Client(base_url=live_server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        for path in ("/participants/P001/sessions/1/start", "/live/pause", "/live/abort"):
            no_token = client.post(path, data={"driver": "synthetic"})
            assert no_token.status_code == 403 and "CSRF" in no_token.text
            wrong = client.post(path, data={"csrf": "not-the-token", "driver": "synthetic"})
            assert wrong.status_code == 403
        with pytest.raises(InvalidStatus) as foreign:
            _ws(live_server, client, origin="http://evil.example")
        assert foreign.value.response.status_code == 403
        with _ws(live_server, client, origin=live_server.url) as ws:
            first = json.loads(ws.recv(timeout=TIMEOUT_S))
            assert first["state"] is None and first["frames"] == []  # nothing started
        nothing = client.post("/live/pause", data={"csrf": csrf_of(client)})
        assert nothing.status_code == 409 and "no session is running" in nothing.text
        cookie = client.cookies["hcsf_login"]
        client.post("/logout", data={"csrf": csrf_of(client)})
    with pytest.raises(InvalidStatus):
        connect(f"ws://127.0.0.1:{live_server.port}/live/ws",
                additional_headers={"Cookie": f"hcsf_login={cookie}"})  # fmt: skip
    with read_only(live_server.engine) as s:
        assert s.scalars(select(SessionRun)).all() == []  # nothing was started


def test_a_refused_start_says_why_and_plotly_is_served_from_the_package(live_server):
    with httpx.Client(base_url=live_server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        early = client.post("/participants/P002/sessions/2/start",
                            data={"csrf": csrf_of(client), "driver": "synthetic"})  # fmt: skip
        assert early.status_code == 409 and "session 1" in early.text
        bad = client.post("/participants/P002/sessions/1/start",
                          data={"csrf": csrf_of(client), "driver": "synthetic", "skill": "9"})  # fmt: skip
        assert bad.status_code == 409 and "skill must be 1–5" in bad.text
        js = client.get("/vendor/plotly.min.js")
        assert js.status_code == 200 and js.headers["content-type"].startswith("text/javascript")
        assert len(js.content) > 1_000_000 and b"plotly.js" in js.content[:2000]
    with read_only(live_server.engine) as s:
        assert s.scalars(select(SessionRun)).all() == []

"""The drive view's server side over a real uvicorn server and SQLite file: the track it draws,
the calibration it stores, and its WebSocket (login, one view per rig, bad messages refused
and counted, never applied)."""

from __future__ import annotations

import asyncio
import json
import time

import httpx
import numpy as np
import pytest
import websockets
from sqlalchemy import select

from hcsf.sim.track_io import default_circuit
from hcsf.store.db import read_only
from hcsf.store.models import AuditLog
from hcsf.study.telemetry import Frame
from hcsf.web.calibration import calibration_path, load_calibration
from hcsf.web.drive import failure_kind
from tests.web.conftest import TIMEOUT_S, csrf_of, log_in
from tests.web.live_rig import serve_rig, until
from tests.web.test_calibration import WHEEL


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        folder = tmp_path_factory.mktemp("drive")
        participants = {"P001": "unassisted", "P002": "unassisted"}
        yield from serve_rig(folder, participants, env=mp.setenv)


@pytest.fixture
def client(rig):
    with httpx.Client(base_url=rig.url, timeout=TIMEOUT_S) as c:
        log_in(c)
        yield c


def _headers(rig, client) -> dict[str, str]:
    return {"Cookie": f"hcsf_login={client.cookies['hcsf_login']}", "Origin": rig.url}


async def _until_async(predicate, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        await asyncio.sleep(0.02)


def _ws_url(rig) -> str:
    return rig.url.replace("http", "ws") + "/drive/ws"


def test_every_drive_page_needs_a_login(rig):
    with httpx.Client(base_url=rig.url, timeout=TIMEOUT_S) as anonymous:
        for path in ("/drive", "/drive/calibrate", "/drive/status", "/drive/track.json"):
            assert anonymous.get(path).headers.get("location") == "/login", path


def test_the_track_comes_from_the_rig_with_its_accelerate_and_brake_arrowheads(rig, client):
    track = client.get("/drive/track.json").json()
    centre = np.column_stack([track["centre"]["x"], track["centre"]["y"]])
    assert len(centre) > 1000 and track["length_m"] > 4000  # the shipped circuit, every 2 m
    assert min(track["width_left"]) > 5 and min(track["width_right"]) > 5
    ref = track["reference"]
    assert set(ref["phase"]) <= {-1, 0, 1} and {-1, 1} <= set(ref["phase"])
    # every arrowhead lies on the road: within the widths of the nearest centre point
    pts = np.column_stack([ref["x"], ref["y"]])
    nearest = np.linalg.norm(pts[:, None, :] - centre[None, ::5, :], axis=2).min(axis=1)
    assert nearest.max() < 7.5


def _frame(x: float, y: float, margin: float) -> Frame:
    tel = {"pose": {"x": x, "y": y, "yaw": 0.0}, "margin": margin}
    return Frame(0, 0.0, 1.0, (0, 0, 0), (0, 0, 0), (0, 0, 0), False, 0, 0, 0, "running", tel)


def test_a_failure_is_named_for_what_it_was(rig, client):
    track = client.get("/drive/track.json").json()
    x, y, h = track["centre"]["x"][0], track["centre"]["y"][0], track["heading"][0]
    off = (x - 30 * np.sin(h), y + 30 * np.cos(h))  # 30 m left of the centre line: off the road
    edge = float(default_circuit().edge_distance_xy([off[0]], [off[1]])[0])
    assert -25 < edge < -22
    assert failure_kind(_frame(x, y, 2.0)) is None
    assert failure_kind(_frame(*off, edge)) == "out_of_track"  # the margin was the edge's
    assert failure_kind(_frame(*off, edge - 1.0)) == "collision"  # an opponent's gap, smaller
    assert failure_kind(_frame(x, y, -0.2)) == "collision"  # on the road: the opponent's gap


def test_the_calibration_is_stored_with_the_rig_and_a_bad_one_refused(rig, client):
    csrf = csrf_of(client)
    body = json.dumps(WHEEL)
    refused = client.post("/drive/calibration", content=body)
    assert refused.status_code == 403 and not calibration_path(rig.data_dir).exists()
    bad = client.post("/drive/calibration", content=json.dumps(WHEEL | {"device": ""}),
                      headers={"X-CSRF-Token": csrf})  # fmt: skip
    assert bad.status_code == 400 and "calibration refused: device" in bad.json()["error"]
    garbled = client.post("/drive/calibration", content="{", headers={"X-CSRF-Token": csrf})
    assert garbled.status_code == 400 and not calibration_path(rig.data_dir).exists()
    ok = client.post("/drive/calibration", content=body, headers={"X-CSRF-Token": csrf})
    assert ok.status_code == 200
    assert load_calibration(rig.data_dir).calibration.device == WHEEL["device"]
    assert client.get("/drive/calibration.json").json()["calibration"]["steer"]["axis"] == 0
    with read_only(rig.engine) as s:
        row = s.scalars(select(AuditLog).where(AuditLog.action == "rig_calibrated")).one()
    assert row.actor == "alice" and row.detail["device"] == WHEEL["device"]


def test_the_socket_refuses_a_page_without_a_login_or_from_another_site(rig, client):
    async def attempt(headers):
        async with websockets.connect(_ws_url(rig), additional_headers=headers) as ws:
            message = json.loads(await ws.recv())
            with pytest.raises(websockets.ConnectionClosed) as closed:
                await ws.recv()
            return message, closed.value.rcvd.code

    message, code = asyncio.run(attempt({"Origin": rig.url}))
    assert message["type"] == "refused" and "log in" in message["message"] and code == 4401
    foreign = _headers(rig, client) | {"Origin": "http://evil.example"}
    assert asyncio.run(attempt(foreign))[1] == 4401


def test_bad_messages_are_refused_and_counted_never_applied_and_a_second_view_is_refused(
    rig, client
):
    live = rig.host.start("P001", 1, driver="person", actor="alice")
    until(lambda: live.status == "running", what="the session to run")
    headers = _headers(rig, client)
    bad = [
        "not json",
        json.dumps({"type": "input", "seq": 1, "u": [0, 2.0, -1]}),  # out of range
        json.dumps({"type": "input", "seq": 2, "u": [0, 1]}),  # malformed
        json.dumps({"type": "input", "seq": 3, "u": [0, 1, -1], "x": "y" * 600}),  # oversized
        json.dumps({"type": "input", "seq": 4, "u": [0, "1", -1]}),
    ]

    async def drive() -> tuple[dict, str, int]:
        async with websockets.connect(_ws_url(rig), additional_headers=headers) as ws:
            await ws.send(json.dumps({"type": "input", "seq": 0, "u": [0.5, 1, -1]}))
            for text in bad:
                await ws.send(text)
            await ws.send(b"\x00\x01")
            # a good input after the bad ones: once it is in, every bad one was handled before
            await ws.send(json.dumps({"type": "input", "seq": 9, "u": [-0.25, 1, -1]}))
            await _until_async(lambda: live.input.pushes >= 2)
            assert live.input.pushes == 2  # nothing refused reached the loop
            assert list(live.input.read()) == [-0.25, 1.0, -1.0]
            async with websockets.connect(_ws_url(rig), additional_headers=headers) as second:
                refusal = json.loads(await second.recv())
                with pytest.raises(websockets.ConnectionClosed) as closed:
                    await second.recv()
            status = client.get("/drive/status.json").json()
            frames = []
            while len(frames) < 3:
                msg = json.loads(await ws.recv())
                if msg["type"] == "frame":
                    frames.append(msg)
            return status, refusal["message"], closed.value.rcvd.code, frames

    status, refusal, code, frames = asyncio.run(drive())
    assert "another drive view is already connected" in refusal and code == 4409
    assert status["connected"] and status["refused"] == 6 and status["inputs"] == 2
    reasons = " | ".join(status["last_refusals"])
    for reason in ("not JSON", "throttle 2 outside [-1, 1]", "u must be a list of 3 numbers",
                   "over the limit", "throttle must be a number", "binary"):  # fmt: skip
        assert reason in reasons
    assert status["input"]["pushes"] == 2
    assert all(f["cue"] is None for f in frames)  # an unassisted session: never a cue
    assert live.status in ("running", "paused")  # the loop went on (paused once the view left)
    until(lambda: live.status == "paused", 5, "the session to pause when the view left")
    assert "drive view lost its connection" in live.message
    rig.host.abort("alice", "test over")
    assert live.wait(30) and live.result.steps > 0

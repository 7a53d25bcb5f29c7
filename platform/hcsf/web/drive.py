"""The drive view: the rig's screen (``/drive``), its WebSocket, the track it draws, the
wheel calibration (``/drive/calibrate``) and the experimenter's view of the link (``/drive/status``).

The page (templates/drive.html, static/drive/) renders the track and the cars with three.js
and sends the driver's wheel, pedals or keyboard over ``/drive/ws``; this module relays the
inputs into the running session's ``LiveInput`` and the session's telemetry frames and status
to the page. It reaches the session only through the live host (``app.state.live``,
hcsf.web.live): ``current()``, the session's ``input``, ``publisher``, ``control`` and
``status``. See docs/drive.md.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from typing import Any

from fastapi import APIRouter, HTTPException, Request, WebSocket
from fastapi.responses import JSONResponse, Response
from starlette.websockets import WebSocketDisconnect, WebSocketState

from hcsf.services.sessions import record_run_event
from hcsf.store import audit
from hcsf.store.accounts import find_login
from hcsf.store.db import read_only, transaction
from hcsf.web.calibration import (
    CalibrationError,
    load_calibration,
    parse_calibration,
    save_calibration,
)
from hcsf.web.deps import Ctx, CurrentLogin
from hcsf.web.drive_link import DriveLink, LinkCounters
from hcsf.web.drive_messages import (
    InputMessage,
    Refused,
    StatsMessage,
    frame_message,
    parse_message,
    status_message,
)
from hcsf.web.pages import render
from hcsf.web.security import LOGIN_COOKIE, same_token
from hcsf.web.track_view import rig_geometry, rig_track

router = APIRouter()

POLL_S = 0.005
"""How often the socket looks for new frames and status changes (the loop publishes at 30 Hz)."""
HEARTBEAT_S = 0.25
"""The server repeats the status at least this often, so the page can tell a silent link."""
DROP_AFTER_S = 2.0
"""A page that sent nothing for this long (it sends every animation frame) is gone."""
DRIVING = ("countdown", "running")
EDGE_TOLERANCE_M = 0.05
"""The edge distance recomputed from the pose may differ this much from the simulator's."""

CLOSE_REFUSED = 4409
CLOSE_UNAUTHORISED = 4401
CLOSE_DROPPED = 4408


def _page(request: Request, name: str, login, **values) -> Response:
    return render(request, name, login=login, **values)


def link_of(app) -> DriveLink:
    """The app's one drive link (made on first use)."""
    link = getattr(app.state, "drive_link", None)
    if link is None:
        link = app.state.drive_link = DriveLink()
    return link


def live_host(app):
    """The live host of hcsf.web.live, or None where the app runs none."""
    return getattr(app.state, "live", None)


# --- pages ----------------------------------------------------------------------------------


@router.get("/drive")
def drive_page(request: Request, login: CurrentLogin) -> Response:
    """The rig's screen: briefing, countdown, the drive, the finish screen."""
    return _page(request, "drive.html", login)


@router.get("/drive/calibrate")
def calibrate_page(request: Request, login: CurrentLogin, ctx: Ctx) -> Response:
    """The experimenter's once-per-rig wheel and pedal calibration."""
    try:
        stored = load_calibration(ctx.settings.data_dir)
        problem = ""
    except CalibrationError as exc:
        stored, problem = None, str(exc)
    return _page(request, "drive_calibrate.html", login, stored=stored, problem=problem)


@router.get("/drive/status")
def status_page(request: Request, login: CurrentLogin) -> Response:
    """The experimenter's view of the drive link: connected, stale inputs, refused messages."""
    return _page(request, "drive_status.html", login, status=drive_status(request.app))


@router.get("/drive/status.json")
def status_json(request: Request, login: CurrentLogin) -> dict[str, Any]:
    return drive_status(request.app)


def drive_status(app) -> dict[str, Any]:
    """The link's counters with the session's live input (stale reads) and status."""
    status: dict[str, Any] = link_of(app).status()
    host = live_host(app)
    live = host.current() if host is not None else None
    status["session_status"] = live.status if live is not None else "idle"
    source = getattr(live, "input", None)
    status["input"] = None if source is None else {
        "pushes": source.pushes, "stale_reads": source.stale_reads,
        "stale_spells": source.stale_spells, "stale_now": source.stale,
        "stale_after_ms": round(source.stale_after * 1000),
    }  # fmt: skip
    return status


# --- the track --------------------------------------------------------------------------------


@router.get("/drive/track.json")
async def track_json(request: Request, login: CurrentLogin) -> Response:
    """The rig's track for the renderer: centre line, widths, the reference path's arrowheads."""
    geometry = await asyncio.to_thread(rig_geometry)
    return Response(geometry, media_type="application/json", headers={"Cache-Control": "no-store"})


def failure_kind(frame) -> str | None:
    """What a tick with a negative margin was: ``out_of_track`` when the car's centre left the
    road (the simulator's edge distance), else ``collision`` (the gap to an opponent)."""
    tel = frame.telemetry
    margin = tel.get("margin")
    if margin is None or not margin < 0:
        return None
    pose = tel.get("pose") or {}
    edge = float(rig_track().edge_distance_xy([pose["x"]], [pose["y"]])[0])
    return "out_of_track" if edge < 0 and edge <= margin + EDGE_TOLERANCE_M else "collision"


# --- calibration ------------------------------------------------------------------------------


@router.get("/drive/calibration.json")
def calibration_json(login: CurrentLogin, ctx: Ctx) -> Response:
    """The rig's stored calibration (``null`` before the first)."""
    try:
        stored = load_calibration(ctx.settings.data_dir)
    except CalibrationError as exc:
        return JSONResponse({"calibration": None, "problem": str(exc)})
    return JSONResponse(
        {"calibration": None if stored is None else stored.model_dump(mode="json")["calibration"],
         "saved_at": None if stored is None else stored.saved_at.isoformat(),
         "saved_by": None if stored is None else stored.saved_by}
    )  # fmt: skip


MAX_CALIBRATION_BYTES = 4096


@router.post("/drive/calibration")
async def calibration_save(request: Request, login: CurrentLogin, ctx: Ctx) -> Response:
    """Store the posted calibration as the rig's (JSON body, the login's CSRF token in the
    ``X-CSRF-Token`` header); a bad one is refused with its reason and nothing is written."""
    if not same_token(request.headers.get("x-csrf-token"), login.csrf_token):
        raise HTTPException(403, "the CSRF token is missing or wrong; reload the page")
    body = await request.body()
    if len(body) > MAX_CALIBRATION_BYTES:
        return JSONResponse({"error": f"calibration of {len(body)} bytes is too large"}, 413)
    try:
        calibration = parse_calibration(json.loads(body))
    except CalibrationError as exc:
        return JSONResponse({"error": str(exc)}, 400)
    except ValueError:
        return JSONResponse({"error": "calibration refused: the body is not JSON"}, 400)

    def store():  # a file and a transaction: off the event loop
        stored = save_calibration(ctx.settings.data_dir, calibration, login.username)
        with transaction(ctx.ready_engine()) as s:
            audit.record(s, "rig_calibrated", login.username, study_id=ctx.protocol.study.id,
                         device=calibration.device)  # fmt: skip
        return stored

    stored = await asyncio.to_thread(store)
    return JSONResponse({"saved_at": stored.saved_at.isoformat()})


# --- the socket -------------------------------------------------------------------------------


@router.websocket("/drive/ws")
async def drive_socket(ws: WebSocket) -> None:
    """One drive view's link: inputs in, frames and status out; a second view is refused."""
    app = ws.app
    await ws.accept()
    if not await _logged_in(ws):
        await _refuse(ws, CLOSE_UNAUTHORISED, "log in as an experimenter on this computer first")
        return
    link = link_of(app)
    peer = ws.client.host if ws.client else "unknown"
    token, why = link.attach(peer)
    if token is None:
        await _refuse(ws, CLOSE_REFUSED, why)
        return
    await asyncio.to_thread(rig_track)  # never load the track on the event loop
    stop = asyncio.Event()
    sender = asyncio.create_task(_send_loop(ws, app, link, stop))
    try:
        reason = await _receive_loop(ws, app, link)
    finally:
        stop.set()
        await asyncio.gather(sender, return_exceptions=True)
        link.detach(token)
    await asyncio.to_thread(_lost, app, link, reason)
    if ws.client_state == WebSocketState.CONNECTED:
        with contextlib.suppress(RuntimeError, WebSocketDisconnect):  # the page closed it first
            await ws.close(CLOSE_DROPPED, reason[:100])


async def _logged_in(ws: WebSocket) -> bool:
    """An experimenter's login cookie, on a socket opened by this server's own page."""
    origin = ws.headers.get("origin")
    host = ws.headers.get("host")
    if origin is not None and origin.split("://", 1)[-1] != host:
        return False
    token = ws.cookies.get(LOGIN_COOKIE)
    if not token:
        return False
    ctx = ws.app.state.context

    def check() -> bool:
        with read_only(ctx.ready_engine()) as s:
            return find_login(s, token) is not None

    return await asyncio.to_thread(check)


async def _refuse(ws: WebSocket, code: int, message: str) -> None:
    await ws.send_json({"type": "refused", "message": message})
    await ws.close(code, message[:120])


async def _receive_loop(ws: WebSocket, app, link: DriveLink) -> str:
    """Apply the page's inputs until it closes or falls silent; returns why it ended."""
    while True:
        try:
            msg = await _receive(ws)
        except TimeoutError:
            return f"nothing received for {DROP_AFTER_S:g} s"
        except (WebSocketDisconnect, RuntimeError):
            return "closed by the page"
        if msg["type"] == "websocket.disconnect":
            return "closed by the page"
        live = _live(app)
        counters = link.for_session(_key(live))
        text = msg.get("text")
        try:
            parsed = parse_message(
                text if text is not None else msg.get("bytes"),
                counters.last_input.seq if counters.last_input else -1,
            )
        except Refused as exc:
            counters.refused += 1
            counters.reasons.append(str(exc))
            continue
        if isinstance(parsed, StatsMessage):
            counters.fps = parsed.fps
        else:
            _apply(live, counters, parsed)


async def _receive(ws: WebSocket) -> dict[str, Any]:
    """The next message; ``TimeoutError`` after ``DROP_AFTER_S`` s of silence. A timer that
    fires late (this event loop was busy) is checked once more against what already arrived."""
    try:
        return await asyncio.wait_for(ws.receive(), DROP_AFTER_S)
    except TimeoutError:
        return await asyncio.wait_for(ws.receive(), 0.05)


def _apply(live, counters: LinkCounters, message: InputMessage) -> None:
    """Push a validated input into the session's LiveInput (only a person's active session)."""
    source = getattr(live, "input", None)
    if live is None or source is None or not live.active:
        counters.ignored += 1
        return
    try:
        source.push(message.u)
    except ValueError as exc:  # validated already; LiveInput counts its own refusals
        counters.refused += 1
        counters.reasons.append(str(exc))
        return
    counters.inputs += 1
    counters.last_input, counters.last_input_at = message, time.monotonic()


async def _send_loop(ws: WebSocket, app, link: DriveLink, stop: asyncio.Event) -> None:
    """Frames and status changes to the page as they come, the status at least every 0.25 s."""
    key: object = ()
    last_step, last_status, last_sent = -1, None, 0.0
    assisted = False
    try:
        while not stop.is_set():
            live = _live(app)
            if _key(live, True) != key:
                key, last_step, last_status = _key(live, True), -1, None
                assisted = _assisted(app, live)
            status = live.status if live is not None else "idle"
            now = time.monotonic()
            state = (status, live.message if live is not None else "")
            if state != last_status or now - last_sent >= HEARTBEAT_S:
                await ws.send_json(_status(live, status, state[1]))
                last_status, last_sent = state, now
            if live is not None:
                for frame in live.publisher.since(last_step):
                    message = frame_message(frame, assisted=assisted, failure=failure_kind(frame))
                    message["wall_time"] = frame.wall_time
                    await ws.send_json(message)
                    last_step, last_sent = frame.step, time.monotonic()
            await asyncio.sleep(POLL_S)
    except (WebSocketDisconnect, RuntimeError, ConnectionError):
        return
    except Exception as exc:  # a bug here must show, and the page must see the link end
        link.counters.reasons.append(f"the server's sender failed: {type(exc).__name__}: {exc}")
        with contextlib.suppress(Exception):
            await ws.close(CLOSE_DROPPED, "the server's sender failed")
        raise


def _status(live, status: str, message: str) -> dict[str, Any]:
    """The status message: with the session's number, length and briefing (nothing that names a
    filter or a group: the briefing is the protocol's text for that session, the same for all)
    and when it was started (``started``: a new value is a new session, whose frames count from
    step 0 again)."""
    if live is None:
        return status_message("idle", "waiting for the experimenter to start a session")
    return status_message(
        status, message, session=live.number, briefing=live.briefing,
        duration_s=live.duration_s, driver=live.driver, started=live.started_at,
    )  # fmt: skip


def _live(app):
    host = live_host(app)
    return host.current() if host is not None else None


def _key(live, identity: bool = False):
    if live is None:
        return None
    return (live.code, live.number, id(live)) if identity else (live.code, live.number)


def _assisted(app, live) -> bool:
    """Whether the session's condition has a filter at all (the cues never show otherwise)."""
    if live is None:
        return False
    try:
        return app.state.context.protocol.condition(live.condition).filter != "none"
    except Exception:  # an unknown condition shows no cues
        return False


def _lost(app, link: DriveLink, why: str) -> None:
    """The drive view is gone: pause a person's session (its data is kept), count it, audit it."""
    live = _live(app)
    counters = link.for_session(_key(live))
    counters.drops += 1
    if live is None or live.input is None or live.status not in DRIVING:
        return
    if live.control.aborted.is_set():  # ending already: nothing to hold
        return
    t = live.progress.t if live.progress is not None else 0.0
    live.control.pause(
        f"the drive view lost its connection ({why}) at {t:.1f} s: session paused, the data so "
        "far is kept; reconnect the drive view, then resume (or abort)",
        by="drive view",
    )
    _audit_lost(app, live, why, t)


def _audit_lost(app, live, why: str, t: float) -> None:
    ctx = app.state.context
    record_run_event(ctx.ready_engine(), ctx.protocol, live.code, live.number, "drive_view_lost",
                     "drive view", t=round(t, 2), reason=why)  # fmt: skip

"""The experimenter's live session routes: start a participant's next session on the rig, pause,
resume and abort it, and watch its telemetry on /live (plotly charts over a WebSocket).

Every route needs a login and every form carries its CSRF token (as the dashboard's); the
WebSocket is refused at the handshake without a live login cookie or from another origin.
The routes reach the session only through ``app.state.live`` (``hcsf.web.live.LiveHost``).
"""

from __future__ import annotations

import asyncio
import json
import time
from importlib.util import find_spec
from pathlib import Path
from typing import Annotated, Any
from urllib.parse import urlsplit

from fastapi import APIRouter, Form, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, RedirectResponse, Response

from hcsf.errors import HcsfError
from hcsf.store.accounts import Login, find_login
from hcsf.store.db import read_only
from hcsf.web.deps import CheckedLogin, CurrentLogin, KnownCode
from hcsf.web.live import LiveHost, LiveSession, frame_json
from hcsf.web.pages import render
from hcsf.web.security import LOGIN_COOKIE

router = APIRouter()

SEND_EVERY_S = 0.05
"""The WebSocket sends the new frames every 50 ms (20 updates/s while a session runs)."""
STATE_EVERY_S = 1.0
"""Without new frames (countdown, pause, ended) it still sends the state once a second."""
RECHECK_LOGIN_S = 2.0
"""How often an open WebSocket checks that its login is still live (a logout ends it)."""
POLICY_VIOLATION = 1008


def _host(request: Request) -> LiveHost:
    return request.app.state.live


def _page(request: Request, login: Login, status_code: int = 200, **values: Any) -> Response:
    live = _host(request).current()
    protocol = request.app.state.context.protocol
    labels = {c.code: c.label for c in protocol.conditions}
    return render(request, "live.html", status_code, login=login, live=live,
                  state=live.state() if live else None, labels=labels, **values)  # fmt: skip


@router.post("/participants/{code}/sessions/{number}/start")
def start_session(
    request: Request,
    login: CheckedLogin,
    code: KnownCode,
    number: int,
    driver: Annotated[str, Form()] = "person",
    skill: Annotated[str, Form()] = "3",
) -> Response:
    """Start session ``number`` of ``code`` on the rig (a person, or a synthetic driver)."""
    try:
        level = int(skill)
    except ValueError:
        level = 0
    try:
        _host(request).start(code, number, driver, level, actor=login.username)  # type: ignore[arg-type]
    except HcsfError as e:
        return _page(request, login, 409, error=str(e))
    return RedirectResponse("/live", status_code=303)


LIVE_PAGE_CSP = (
    "default-src 'self'; style-src 'self' 'unsafe-inline'; frame-ancestors 'none'; "
    "form-action 'self'"
)
"""The live page's policy: the app's, but plotly.js sets inline styles on its charts (styles
only: no inline script, no eval, nothing from another origin)."""


@router.get("/live")
def live_page(request: Request, login: CurrentLogin) -> Response:
    """The session on the rig: its state, controls and live charts."""
    response = _page(request, login)
    response.headers["Content-Security-Policy"] = LIVE_PAGE_CSP
    return response


@router.post("/live/pause")
def pause(request: Request, login: CheckedLogin) -> Response:
    return _control(request, login, lambda host: host.pause(login.username))


@router.post("/live/resume")
def resume(request: Request, login: CheckedLogin) -> Response:
    return _control(request, login, lambda host: host.resume(login.username))


@router.post("/live/abort")
def abort(request: Request, login: CheckedLogin, reason: Annotated[str, Form()] = "") -> Response:
    return _control(request, login, lambda host: host.abort(login.username, reason))


def _control(request: Request, login: Login, action) -> Response:
    try:
        action(_host(request))
    except HcsfError as e:
        return _page(request, login, 409, error=str(e))
    return RedirectResponse("/live", status_code=303)


@router.get("/vendor/plotly.min.js")
def plotly_js() -> Response:
    """plotly.js from the installed plotly package (a dependency): never a CDN, works offline."""
    path = plotly_js_path()
    if path is None:
        raise HTTPException(404, "plotly.min.js is not installed (pip install plotly)")
    return FileResponse(path, media_type="text/javascript",
                        headers={"Cache-Control": "public, max-age=86400"})  # fmt: skip


def plotly_js_path() -> Path | None:
    """The plotly.min.js bundled in the installed ``plotly`` package (found without importing it)."""
    spec = find_spec("plotly")
    for folder in (spec.submodule_search_locations or []) if spec else []:
        path = Path(folder) / "package_data" / "plotly.min.js"
        if path.is_file():
            return path
    return None


# --- the telemetry WebSocket ------------------------------------------------------------------


def _ws_login(websocket: WebSocket) -> Login | None:
    """The live login behind the handshake's cookie (None without one)."""
    token = websocket.cookies.get(LOGIN_COOKIE)
    if not token:
        return None
    engine = websocket.app.state.context.ready_engine()
    with read_only(engine) as s:
        return find_login(s, token)


def same_origin(websocket: WebSocket) -> bool:
    """A browser's handshake names its page's origin: it must be this server (no other site's
    page may open the stream with the experimenter's cookie). A client without Origin passes."""
    origin = websocket.headers.get("origin")
    if origin is None:
        return True
    return urlsplit(origin).netloc.lower() == websocket.headers.get("host", "").lower()


@router.websocket("/live/ws")
async def telemetry(websocket: WebSocket) -> None:
    """Stream the session's frames (batched every 50 ms) and its state, to a logged-in page."""
    if not same_origin(websocket) or await asyncio.to_thread(_ws_login, websocket) is None:
        await websocket.close(code=POLICY_VIOLATION)  # before accept: the handshake gets 403
        return
    await websocket.accept()
    host: LiveHost = websocket.app.state.live
    stream = _Stream()
    checked = time.monotonic()
    try:
        while True:
            message = stream.next(host.current())
            if message is not None:
                await websocket.send_text(message)
            await asyncio.sleep(SEND_EVERY_S)
            if time.monotonic() - checked > RECHECK_LOGIN_S:
                checked = time.monotonic()
                if await asyncio.to_thread(_ws_login, websocket) is None:
                    await websocket.close(code=POLICY_VIOLATION, reason="logged out")
                    return
    except (WebSocketDisconnect, RuntimeError):
        return  # the page went away


class _Stream:
    """What one WebSocket has sent: the session it follows and its newest frame's step."""

    def __init__(self) -> None:
        self.session: LiveSession | None = None
        self.step = -1
        self.state: dict[str, Any] | None = None
        self.sent_at = 0.0

    def next(self, live: LiveSession | None) -> str | None:
        """The next message: the new frames and the state; None when nothing is new."""
        if live is not self.session:  # a new session (or the first): start from its frames
            self.session, self.step, self.state = live, -1, None
        frames = live.publisher.since(self.step) if live is not None else []
        state = live.state() if live is not None else None
        now = time.monotonic()
        if not frames and state == self.state and now - self.sent_at < STATE_EVERY_S:
            return None
        if frames:
            self.step = frames[-1].step
        self.state, self.sent_at = state, now
        return json.dumps(
            {"state": state, "frames": [frame_json(f) for f in frames], "sent_at": time.time()},
            allow_nan=False,
        )

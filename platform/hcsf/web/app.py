"""The web app: `create_app(settings)` builds the AppContext the CLI uses and mounts one
router per audience (experimenter logins, the dashboard, the participant's tablet, the
analysis report) and the JSON API under /api/v1 (its OpenAPI schema at
/api/v1/openapi.json).

Pages are rendered on the server from templates/ with static/style.css; the tablet's one
script (static/tablet.js) is plain JavaScript shipped as it is: there is no front-end build
step. Errors under /api/ are JSON (`{"detail": "..."}`), everywhere else an HTML page. The
live session host (``hcsf.web.live.LiveHost``, in ``app.state.live``) runs one session at a
time on the rig; ``live_routes`` starts, pauses and aborts it and streams its telemetry to the
live page over a WebSocket; ``drive`` serves the drive view that feeds it a person's input.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from sqlalchemy.exc import SQLAlchemyError
from starlette.exceptions import HTTPException as StarletteHTTPException

from hcsf.context import AppContext
from hcsf.errors import HcsfError
from hcsf.settings import Settings
from hcsf.store.accounts import Login, find_login
from hcsf.store.db import read_only
from hcsf.store.studies import ProtocolMismatch
from hcsf.web import api, auth, dashboard, drive, live_routes, replay, report, tablet
from hcsf.web.deps import LoginRequired
from hcsf.web.limits import BodyLimit, validation_message
from hcsf.web.live import LiveHost, LiveOptions
from hcsf.web.pages import HERE, render
from hcsf.web.security import LOGIN_COOKIE, LoginRateLimit, SecurityHeaders, SetupLink

SECURITY_HEADERS = {
    "X-Frame-Options": "DENY",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Content-Security-Policy": "default-src 'self'; frame-ancestors 'none'; form-action 'self'",
    "Cache-Control": "no-store",
}


def create_app(
    settings: Settings,
    setup_link: SetupLink | None = None,
    live: LiveOptions | None = None,
    reports_dir: Path | None = None,
) -> FastAPI:
    """The app on the study database and protocol that `settings` name.

    `setup_link` is the one-time link `hcsf serve` prints when no account exists yet; `live`
    how the rig's sessions run (default: the protocol's full length, a 5 s countdown);
    `reports_dir` where the analysis reports are kept (default: the data folder's `reports/`;
    the demo keeps its own, its first report already made).
    """
    app = FastAPI(
        title="HCSF Study",
        summary="The questionnaire tablet's and the dashboard's JSON API",
        version="1",
        docs_url=None,
        redoc_url=None,
        openapi_url=f"{api.PREFIX}/openapi.json",
        lifespan=_lifespan,
    )
    app.state.context = AppContext(settings)
    app.state.setup_link = setup_link
    app.state.login_limit = LoginRateLimit()
    app.state.reports = report.Reports(reports_dir or settings.data_dir / "reports")
    app.state.live = LiveHost(app.state.context, live)
    app.mount("/static", StaticFiles(directory=HERE / "static"), name="static")
    # The API (every tablet tap) and the tablet page first: a request is matched against the
    # routes in this order, and no other router's paths overlap theirs (/api/v1/..., /t/...).
    app.include_router(api.router)
    app.include_router(tablet.router, include_in_schema=False)
    app.include_router(auth.router, include_in_schema=False)
    app.include_router(dashboard.router, include_in_schema=False)
    app.include_router(report.router, include_in_schema=False)
    app.include_router(live_routes.router, include_in_schema=False)
    app.include_router(drive.router, include_in_schema=False)
    app.include_router(replay.router, include_in_schema=False)
    app.add_middleware(BodyLimit, prefix="/api/")
    app.add_middleware(SecurityHeaders, headers=SECURITY_HEADERS)  # outermost: on a 413 too

    def openapi() -> dict:
        """FastAPI's schema, with the protocol's item ids (data, not code) as `item_id`'s values."""
        if app.openapi_schema is None:
            from fastapi.openapi.utils import get_openapi

            schema = get_openapi(title=app.title, version=app.version, summary=app.summary,
                                 routes=app.routes)  # fmt: skip
            items = [i.id for i in app.state.context.protocol.questionnaire.items]
            app.openapi_schema = api.describe_items(schema, items)
        return app.openapi_schema

    app.openapi = openapi

    @app.exception_handler(LoginRequired)
    async def to_login(request: Request, exc: LoginRequired) -> Response:
        return RedirectResponse("/login", status_code=303)

    @app.exception_handler(StarletteHTTPException)  # FastAPI's and the router's own (404, 405)
    async def http_error(request: Request, exc: StarletteHTTPException) -> Response:
        response = _error(request, exc.status_code, str(exc.detail))
        response.headers.update(exc.headers or {})
        return response

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> Response:
        status, message = validation_message(exc)
        return _error(request, status, message)

    @app.exception_handler(HcsfError)
    async def refused(request: Request, exc: HcsfError) -> Response:
        return _error(request, 409 if isinstance(exc, ProtocolMismatch) else 400, str(exc))

    return app


def _error(request: Request, status_code: int, message: str) -> Response:
    """A refusal: JSON under /api/, the error page elsewhere (with the navigation for a
    logged-in experimenter, so that a wrong link is never a dead end)."""
    if request.url.path.startswith("/api/"):
        return JSONResponse({"detail": message}, status_code=status_code)
    title = "Not found" if status_code == 404 else "Refused"
    return render(request, "error.html", status_code, message=message, title=title,
                  login=_login_of(request))  # fmt: skip


def _login_of(request: Request) -> Login | None:
    """The experimenter logged in with this request's cookie, for an error page's navigation;
    None on the tablet's pages, without a login, or when the database cannot say."""
    token = request.cookies.get(LOGIN_COOKIE)
    if not token or request.url.path.startswith("/t/"):
        return None
    try:
        with read_only(request.app.state.context.engine) as s:
            return find_login(s, token)
    except (HcsfError, SQLAlchemyError):
        return None


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    app.state.live.server_loop = asyncio.get_running_loop()  # its thread relays input
    app.state.live.watch_orphans()  # runs a dead runner left running: interrupted, at once
    if app.state.live.options.warm_up:
        app.state.live.warm_up()
    try:
        yield
    finally:
        app.state.live.close()  # a running session is aborted, what it drove is stored
        app.state.context.close()  # release the engine's pooled connections

"""The web app: `create_app(settings)` builds the AppContext the CLI uses and mounts one
router per audience (experimenter logins, the dashboard, the participant's tablet).

Pages are rendered on the server from templates/ with static/style.css; there is no
front-end build step. The live session host (``hcsf.web.live.LiveHost``, in ``app.state.live``)
runs one session at a time on the rig; ``live_routes`` starts, pauses and aborts it and streams
its telemetry to the live page over a WebSocket.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates

from hcsf.context import AppContext
from hcsf.errors import HcsfError
from hcsf.settings import Settings
from hcsf.web.deps import LoginRequired
from hcsf.web.live import LiveOptions
from hcsf.web.security import LoginRateLimit, SetupLink

HERE = Path(__file__).parent
templates = Jinja2Templates(directory=HERE / "templates")

SECURITY_HEADERS = {
    "X-Frame-Options": "DENY",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Content-Security-Policy": "default-src 'self'; frame-ancestors 'none'; form-action 'self'",
    "Cache-Control": "no-store",
}


def render(request: Request, name: str, status_code: int = 200, **values: object) -> HTMLResponse:
    """A page from templates/ with `values`."""
    return templates.TemplateResponse(request, name, values, status_code=status_code)


def create_app(
    settings: Settings, setup_link: SetupLink | None = None, live: LiveOptions | None = None
) -> FastAPI:
    """The app on the study database and protocol that `settings` name.

    `setup_link` is the one-time link `hcsf serve` prints when no account exists yet; `live`
    how the rig's sessions run (default: the protocol's full length, a 5 s countdown).
    """
    from hcsf.web import auth, dashboard, live_routes, tablet
    from hcsf.web.live import LiveHost

    app = FastAPI(
        title="HCSF Study", docs_url=None, redoc_url=None, openapi_url=None, lifespan=_lifespan
    )
    app.state.context = AppContext(settings)
    app.state.setup_link = setup_link
    app.state.login_limit = LoginRateLimit()
    app.state.live = LiveHost(app.state.context, live)
    app.mount("/static", StaticFiles(directory=HERE / "static"), name="static")
    app.include_router(auth.router)
    app.include_router(dashboard.router)
    app.include_router(tablet.router)
    app.include_router(live_routes.router)

    @app.middleware("http")
    async def security_headers(request: Request, call_next):
        response: Response = await call_next(request)
        for key, value in SECURITY_HEADERS.items():
            response.headers.setdefault(key, value)
        return response

    @app.exception_handler(LoginRequired)
    async def to_login(request: Request, exc: LoginRequired) -> Response:
        return RedirectResponse("/login", status_code=303)

    @app.exception_handler(HTTPException)
    async def http_error(request: Request, exc: HTTPException) -> Response:
        response = render(request, "error.html", exc.status_code, message=exc.detail)
        response.headers.update(exc.headers or {})
        return response

    @app.exception_handler(HcsfError)
    async def refused(request: Request, exc: HcsfError) -> Response:
        return render(request, "error.html", 400, message=str(exc))

    return app


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    if app.state.live.options.warm_up:
        app.state.live.warm_up()
    try:
        yield
    finally:
        app.state.live.close()  # a running session is aborted, what it drove is stored
        app.state.context.close()  # release the engine's pooled connections

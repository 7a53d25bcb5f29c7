"""What the routes get through `Depends`: the AppContext (settings, protocol, engine), the
logged-in experimenter, CSRF checks and the tablet token's scope."""

from __future__ import annotations

import time
from typing import Annotated

from fastapi import Depends, Form, HTTPException, Request
from sqlalchemy import Engine
from starlette.concurrency import run_in_threadpool

from hcsf.context import AppContext
from hcsf.protocol import Protocol
from hcsf.store.accounts import Login, find_login
from hcsf.store.db import read_only
from hcsf.store.tablets import TabletError, TabletScope, tablet_scope
from hcsf.web.security import LOGIN_COOKIE, same_token


class LoginRequired(Exception):
    """No live login: the dashboard answers with the login page (see app.py)."""


# The three below are `async def` so that FastAPI runs them on the event loop: a plain `def`
# dependency is sent to the thread pool, and each such hop cost a tap about a millisecond of
# CPU. What may block (the first revision check, loading the protocol) still goes to a thread.


async def context(request: Request) -> AppContext:
    """The app's one AppContext, built by create_app with the CLI's builder."""
    return request.app.state.context


async def engine(request: Request, ctx: Annotated[AppContext, Depends(context)]) -> Engine:
    """The engine on the study database, once it is at the newest revision.

    The revision is checked until a request finds it at the newest (then once per server
    process: the check reads the migration files, milliseconds that every tap would pay).
    """
    if not getattr(request.app.state, "database_ready", False):
        await run_in_threadpool(ctx.ready_engine)
        request.app.state.database_ready = True
    return ctx.engine


PIN_CHECK_S = 1.0
"""How often (at most) a request checks that the study's pin is still the protocol in use."""


async def protocol(request: Request, ctx: Annotated[AppContext, Depends(context)]) -> Protocol:
    """The study protocol (loaded in a thread the first time: it reads and checks files).

    At most every `PIN_CHECK_S` a request also checks the study's pin, so that a protocol
    adopted while the server runs is followed (no folder named) or refused with 409 (a folder
    named: `ProtocolMismatch`) rather than served stale.
    """
    if "protocol" not in ctx.__dict__:
        return await run_in_threadpool(lambda: ctx.protocol)
    state, now = request.app.state, time.monotonic()
    if now >= getattr(state, "pin_check_due", 0.0):
        state.pin_check_due = now + PIN_CHECK_S
        await run_in_threadpool(ctx.follow_pin)
    return ctx.protocol


def client_address(request: Request) -> str:
    return request.client.host if request.client else "unknown"


def current_login(request: Request, db: Annotated[Engine, Depends(engine)]) -> Login:
    """The experimenter logged in with this request's cookie; else LoginRequired."""
    token = request.cookies.get(LOGIN_COOKIE)
    login = None
    if token:
        with read_only(db) as s:
            login = find_login(s, token)
    if login is None:
        raise LoginRequired()
    return login


def checked_login(
    login: Annotated[Login, Depends(current_login)], csrf: Annotated[str, Form()] = ""
) -> Login:
    """The login of a state-changing form, once its CSRF token matches the login's."""
    if not same_token(csrf, login.csrf_token):
        raise HTTPException(403, "the form's CSRF token is missing or wrong; reload the page")
    return login


def tablet(token: str, db: Annotated[Engine, Depends(engine)]) -> TabletScope:
    """The participant and session of the tablet link `token` (from the URL path)."""
    try:
        with read_only(db) as s:
            return tablet_scope(s, token)
    except TabletError as e:
        raise HTTPException(404, str(e)) from None


Ctx = Annotated[AppContext, Depends(context)]
Db = Annotated[Engine, Depends(engine)]
Proto = Annotated[Protocol, Depends(protocol)]
CurrentLogin = Annotated[Login, Depends(current_login)]
CheckedLogin = Annotated[Login, Depends(checked_login)]
Tablet = Annotated[TabletScope, Depends(tablet)]


def known_code(code: str, login: CurrentLogin, db: Db, protocol: Proto) -> str:
    """The path's participant code once the study has that participant (after the login, so
    that nobody learns which codes exist); else 404, the error page with the navigation."""
    from hcsf.store.participants import ParticipantError, get_participant

    try:
        with read_only(db) as s:
            get_participant(s, protocol.study.id, code)
    except ParticipantError as e:
        raise HTTPException(404, str(e)) from None
    return code


KnownCode = Annotated[str, Depends(known_code)]

"""Experimenter logins: the login page (rate-limited), logout, and the one-time set-up link
where the first account is made. Forms before a login carry a double-submit CSRF token."""

from __future__ import annotations

import secrets
from typing import Annotated

from fastapi import APIRouter, Form, HTTPException, Request
from fastapi.responses import RedirectResponse, Response

from hcsf.store.accounts import (
    LOGIN_LIFETIME,
    AccountError,
    add_experimenter,
    authenticate,
    end_login,
    has_active_account,
    record_failed_login,
    start_login,
)
from hcsf.store.db import read_only, transaction
from hcsf.web.deps import CheckedLogin, Db, client_address
from hcsf.web.pages import render
from hcsf.web.security import FORM_COOKIE, LOGIN_COOKIE, is_loopback, same_token

router = APIRouter()


def _form_page(request: Request, name: str, status_code: int = 200, **values: object) -> Response:
    """A pre-login form page, with the double-submit cookie its form repeats."""
    form_token = request.cookies.get(FORM_COOKIE) or secrets.token_urlsafe(32)
    response = render(request, name, status_code, form_token=form_token, **values)
    response.set_cookie(FORM_COOKIE, form_token, httponly=True, samesite="strict", path="/")
    return response


def _check_form_token(request: Request, form_token: str) -> None:
    if not same_token(form_token, request.cookies.get(FORM_COOKIE)):
        raise HTTPException(403, "the form's CSRF token is missing or wrong; reload the page")


def set_login_cookie(response: Response, token: str) -> None:
    """The login cookie: HttpOnly (no script reads it), SameSite=Strict (no other site sends it)."""
    response.set_cookie(
        LOGIN_COOKIE,
        token,
        max_age=int(LOGIN_LIFETIME.total_seconds()),
        httponly=True,
        samesite="strict",
        path="/",
    )


@router.get("/login")
def login_page(request: Request) -> Response:
    return _form_page(request, "login.html")


@router.post("/login")
def login(
    request: Request,
    db: Db,
    username: Annotated[str, Form()] = "",
    password: Annotated[str, Form()] = "",
    form_token: Annotated[str, Form()] = "",
) -> Response:
    """Check the password; after 5 failures from one address within 5 minutes, answer 429.

    Each failed check is a `login_failed` audit row (the username as typed, the address); a
    429 checks nothing and writes nothing."""
    _check_form_token(request, form_token)
    limit, client = request.app.state.login_limit, client_address(request)
    wait = limit.retry_after(client)
    if wait:
        raise HTTPException(
            429,
            f"too many failed logins from this address; try again in {wait} s",
            headers={"Retry-After": str(wait)},
        )
    with read_only(db) as s:  # the hash check holds no write lock
        person = authenticate(s, username, password)
    if person is None:
        limit.failed(client)
        with transaction(db) as s:  # same for an unknown name and a wrong password
            record_failed_login(s, username, client)
        return _form_page(request, "login.html", 401, error="wrong username or password",
                          username=username)  # fmt: skip
    limit.succeeded(client)
    with transaction(db) as s:
        token = start_login(s, s.merge(person))
    response = RedirectResponse("/", status_code=303)
    set_login_cookie(response, token)
    return response


@router.post("/logout")
def logout(request: Request, db: Db, login: CheckedLogin) -> Response:
    """End the login on the server (the cookie stops working at once) and drop the cookie."""
    with transaction(db) as s:
        end_login(s, request.cookies.get(LOGIN_COOKIE, ""))
    response = RedirectResponse("/login", status_code=303)
    response.delete_cookie(LOGIN_COOKIE, path="/", httponly=True, samesite="strict")
    return response


def _setup_allowed(request: Request, token: str) -> None:
    """The set-up link works once, from this machine only, while it is the one printed."""
    link = request.app.state.setup_link
    if not is_loopback(client_address(request)):
        raise HTTPException(403, "the set-up link works only from the lab PC itself (loopback)")
    if link is None or not link.matches(token):
        raise HTTPException(
            404, "this set-up link is not valid (it works once); use `hcsf user add`"
        )


@router.get("/setup/{token}")
def setup_page(request: Request, token: str) -> Response:
    _setup_allowed(request, token)
    return _form_page(request, "setup.html", token=token)


@router.post("/setup/{token}")
def setup(
    request: Request,
    db: Db,
    token: str,
    username: Annotated[str, Form()] = "",
    password: Annotated[str, Form()] = "",
    display_name: Annotated[str, Form()] = "",
    form_token: Annotated[str, Form()] = "",
) -> Response:
    """Create the first experimenter account and log them in; the link is then spent."""
    _setup_allowed(request, token)
    _check_form_token(request, form_token)
    link = request.app.state.setup_link
    with link.lock:
        _setup_allowed(request, token)
        with read_only(db) as s:
            if has_active_account(s):
                link.spend()
                raise HTTPException(409, "an experimenter account exists already; log in instead")
        try:
            with transaction(db) as s:
                person = add_experimenter(s, username, password, username, display_name)
                login_token = start_login(s, person)
        except AccountError as e:
            return _form_page(request, "setup.html", 400, token=token, error=str(e),
                              username=username, display_name=display_name)  # fmt: skip
        link.spend()
    response = RedirectResponse("/", status_code=303)
    set_login_cookie(response, login_token)
    return response

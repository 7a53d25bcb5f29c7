"""Logins against a real uvicorn server: passwords, rate limit, CSRF, cookie flags, set-up link."""

from __future__ import annotations

import socket

import httpx
import pytest
from sqlalchemy import select

from hcsf.store.db import read_only
from hcsf.store.models import AuditLog, Participant
from hcsf.store.session_models import Experimenter
from tests.web.conftest import PASSWORD, TIMEOUT_S, csrf_of, hidden, log_in, serve


def test_login_opens_the_dashboard_and_logout_ends_it(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        assert client.get("/").headers["location"] == "/login"
        response = log_in(client)
        assert response.status_code == 303 and response.headers["location"] == "/"
        page = client.get("/")
        assert (
            page.status_code == 200
            and "Alice A." in page.text
            and "Participants registered" in page.text
        )
        cookie = client.cookies["hcsf_login"]
        out = client.post("/logout", data={"csrf": csrf_of(client)})
        assert out.status_code == 303 and out.headers["location"] == "/login"
    # the old cookie no longer works, even if a client kept it
    with httpx.Client(
        base_url=server.url, cookies={"hcsf_login": cookie}, timeout=TIMEOUT_S
    ) as stale:
        assert stale.get("/").status_code == 303
    with read_only(server.engine) as s:
        actions = [r.action for r in s.scalars(select(AuditLog).order_by(AuditLog.id))]
    assert actions[-2:] == ["login", "logout"]


def test_a_wrong_password_is_refused_without_saying_which_part_was_wrong(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        wrong = log_in(client, password="not the password")
        unknown = log_in(client, username="mallory")
        assert wrong.status_code == unknown.status_code == 401
        assert (
            "wrong username or password" in wrong.text
            and "wrong username or password" in unknown.text
        )
        assert "hcsf_login" not in client.cookies
        assert client.get("/").status_code == 303


def test_each_failed_login_is_audited_with_the_username_as_typed_and_the_address(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        assert log_in(client, password="not the password").status_code == 401
        assert log_in(client, username=" Mallory'; --").status_code == 401
        for _ in range(3):
            log_in(client, password="guess")
        assert log_in(client).status_code == 429  # the limit is as before: 5 failures
    with read_only(server.engine) as s:
        rows = s.scalars(select(AuditLog).where(AuditLog.action == "login_failed")).all()
    assert [(r.actor, r.detail) for r in rows[:2]] == [
        ("unknown", {"username": "alice", "client": "127.0.0.1"}),
        ("unknown", {"username": " Mallory'; --", "client": "127.0.0.1"}),
    ]
    assert len(rows) == 5  # the refused (429) attempt checked nothing and wrote nothing


def test_the_login_cookie_is_httponly_and_samesite_strict(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        response = log_in(client)
    header = response.headers["set-cookie"].lower()
    assert "hcsf_login=" in header and "httponly" in header and "samesite=strict" in header
    assert "path=/" in header and "max-age=43200" in header


def test_five_failed_logins_from_one_address_are_rate_limited(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        for _ in range(5):
            assert log_in(client, password="guess").status_code == 401
        limited = log_in(client)  # even the right password waits now
        assert limited.status_code == 429
        assert int(limited.headers["retry-after"]) > 0
        assert "too many failed logins" in limited.text
        assert "hcsf_login" not in client.cookies


def test_forms_without_the_csrf_token_are_refused_and_change_nothing(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        for data in ({}, {"csrf": "forged"}):
            refused = client.post("/participants", data={"code": "P001", "skill": "3", **data})
            assert refused.status_code == 403 and "CSRF" in refused.text
        assert client.post("/logout").status_code == 403
    with read_only(server.engine) as s:
        assert s.scalars(select(Participant)).all() == []
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        client.get("/login")
        no_token = client.post("/login", data={"username": "alice", "password": PASSWORD})
        assert no_token.status_code == 403 and "hcsf_login" not in client.cookies


def test_the_set_up_link_makes_the_first_account_once(fresh_server):
    link = f"/setup/{fresh_server.setup.token}"
    with httpx.Client(base_url=fresh_server.url, timeout=TIMEOUT_S) as client:
        page = client.get(link)
        assert page.status_code == 200 and "Create the first experimenter account" in page.text
        form = {
            "username": "bob",
            "password": "short",
            "form_token": hidden(page.text, "form_token"),
        }
        too_short = client.post(link, data=form)
        assert too_short.status_code == 400 and "at least 10 characters" in too_short.text
        made = client.post(link, data={**form, "password": PASSWORD, "display_name": "Bob"})
        assert made.status_code == 303 and "hcsf_login" in client.cookies
        assert client.get("/").status_code == 200
        again = client.post(link, data={**form, "username": "eve", "password": PASSWORD})
        assert again.status_code == 404 and "works once" in again.text
        assert client.get(link).status_code == 404
    with read_only(fresh_server.engine) as s:
        assert [p.username for p in s.scalars(select(Experimenter))] == ["bob"]
        row = s.scalars(select(AuditLog).where(AuditLog.action == "experimenter_added")).one()
    assert row.actor == "bob"


def _lan_address() -> str | None:
    """This machine's address on a non-loopback interface, if it has one."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # no packet is sent: this only picks the outgoing interface
        except OSError:
            return None
        address = s.getsockname()[0]
    return None if address.startswith("127.") else address


def test_the_set_up_link_is_refused_from_another_computer(db_url):
    from hcsf.web.security import SetupLink

    address = _lan_address()
    if address is None:
        pytest.skip("this machine has no non-loopback IPv4 interface to connect from")
    setup = SetupLink()
    for running in serve(db_url, host="0.0.0.0", setup=setup):
        remote = f"http://{address}:{running.port}"
        with httpx.Client(base_url=remote, timeout=TIMEOUT_S) as client:
            refused = client.get(f"/setup/{setup.token}")
            assert refused.status_code == 403 and "loopback" in refused.text
        with httpx.Client(
            base_url=running.url, timeout=TIMEOUT_S
        ) as local:  # the token was not spent
            assert local.get(f"/setup/{setup.token}").status_code == 200

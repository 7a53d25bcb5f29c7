"""Who may reach what, route by route: every experimenter route refuses without a login (the
list is read from the app, so a new route is covered the day it is added), a tablet token
reaches only its participant's questionnaire, forms without their CSRF token are refused,
and expired tokens and logins are refused."""

from __future__ import annotations

import re
import uuid
from datetime import timedelta

import httpx
import pytest
from fastapi.routing import APIRoute
from sqlalchemy import update

from hcsf.context import settings_from
from hcsf.protocol import packaged_protocol_dir
from hcsf.store.base import utcnow
from hcsf.store.db import transaction
from hcsf.store.session_models import LoginSession
from hcsf.web.app import create_app
from tests.web.conftest import TIMEOUT_S, csrf_of, log_in
from tests.web.test_api import _counts
from tests.web.test_tablet import _answers, _items, drive, registered, tablet_link

# /vendor serves plotly.min.js from the installed plotly package: a public library, like /static.
PUBLIC = (
    "/login",
    "/setup/",
    "/t/",
    "/static",
    "/vendor/",
    "/api/v1/tablet",
    "/api/v1/openapi.json",
)
"""Reached without a login: the login and set-up pages, and the tablet (its own token)."""


def experimenter_routes() -> list[tuple[str, str]]:
    """(method, path with placeholders filled) of every route that needs a login."""
    app = create_app(settings_from(database_url="sqlite://", protocol_dir=packaged_protocol_dir()))
    routes = []
    for route in _flat(app.routes):
        if not isinstance(route, APIRoute) or route.path.startswith(PUBLIC):
            continue
        path = re.sub(r"\{(\w+)(:path)?\}", lambda m: "1" if m.group(1) in ("number", "session")
                      else "0123456789abcdef" if m.group(1) == "state" else "P001", route.path)  # fmt: skip
        routes += [(method, path) for method in sorted(route.methods - {"HEAD"})]
    return routes


def _flat(routes: list) -> list:
    """Every route, those of included routers too (FastAPI keeps them per router)."""
    out = []
    for route in routes:
        included = getattr(route, "original_router", None)
        out += _flat(included.routes) if included is not None else [route]
    return out


ROUTES = experimenter_routes()


def test_the_route_list_covers_the_dashboard_and_the_api():
    paths = {p for _, p in ROUTES}
    assert {"/", "/participants", "/export", "/audit", "/report", "/api/v1/study"} <= paths
    assert ("POST", "/participants/P001/tablet/1") in ROUTES and len(ROUTES) >= 15


@pytest.mark.parametrize(("method", "path"), ROUTES, ids=[f"{m} {p}" for m, p in ROUTES])
def test_every_experimenter_route_refuses_without_a_login(server, method, path):
    before = _counts(server)
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as anonymous:
        registered_by_someone = anonymous.request(method, path, data={"csrf": "x"})
    if path.startswith("/api/"):
        assert registered_by_someone.status_code == 401
        assert "no live experimenter login" in registered_by_someone.json()["detail"]
    else:
        assert registered_by_someone.status_code == 303
        assert registered_by_someone.headers["location"] == "/login"
    assert _counts(server) == before  # not even an audit row


def test_a_tablet_token_reaches_only_its_own_participant(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as experimenter:
        log_in(experimenter)
        registered(experimenter, "P001")
        registered(experimenter, "P002")
        drive(server, "P001", 1)
        drive(server, "P002", 1)
        own = tablet_link(experimenter, "P001", 1).removeprefix("/t/")
        other = tablet_link(experimenter, "P002", 1).removeprefix("/t/")
    item = _items(1)[0]
    bearer = {"Authorization": f"Bearer {other}"}
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S, headers=bearer) as p2:
        p2_device = p2.get("/api/v1/tablet").json()["device_id"]
        p2.put(f"/api/v1/tablet/questionnaires/1/answers/{item}",
               json={"rating": 5, "answer_id": "p2-tap-0001", "device_id": p2_device,
                     "age_ms": 0})  # fmt: skip
    before = _answers(server)
    bearer = {"Authorization": f"Bearer {own}"}
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S, headers=bearer) as p1:
        shown = p1.get("/api/v1/tablet").json()
        assert shown["answers"] == {}  # P002's answer is not shown
        for path in ("/api/v1/participants/P002", "/api/v1/participants/P002/questionnaires/1",
                     "/api/v1/participants", "/api/v1/audit"):  # fmt: skip
            assert p1.get(path).status_code == 401  # a tablet token is no login
        assert p1.get("/participants/P002").status_code == 303
        tap = {"rating": 1, "device_id": shown["device_id"], "age_ms": 0}
        reused = p1.put(f"/api/v1/tablet/questionnaires/1/answers/{item}",
                        json={**tap, "answer_id": "p2-tap-0001"})  # P002's tap id  # fmt: skip
        assert reused.status_code == 409
        foreign = p1.put(
            f"/api/v1/tablet/questionnaires/1/answers/{item}",
            json={**tap, "answer_id": uuid.uuid4().hex, "device_id": p2_device},
        )
        assert foreign.status_code == 403 and "not one of this tablet link's" in foreign.text
        mine = p1.put(f"/api/v1/tablet/questionnaires/1/answers/{item}",
                      json={**tap, "answer_id": uuid.uuid4().hex})  # fmt: skip
        assert mine.status_code == 200
        assert p1.get(f"/t/{other}").status_code == 200  # the link itself is the credential
    assert _answers(server) == [*before, (1, item, 1)]
    page = httpx.get(f"{server.url}/t/{own}", timeout=TIMEOUT_S).text
    assert f'name="{item}" value="1" checked' in page and 'value="5" checked' not in page


FORMS = [
    ("/participants", {"code": "P009", "skill": "3"}),
    ("/participants/P001/assign", {}),
    ("/participants/P001/tablet/1", {}),
    ("/export", {}),
    ("/report", {}),
    ("/logout", {}),
]


@pytest.mark.parametrize(("path", "form"), FORMS, ids=[p for p, _ in FORMS])
def test_a_form_without_its_csrf_token_is_refused(server, path, form):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        client.post("/participants", data={"code": "P001", "skill": "3", "csrf": csrf_of(client)})
        before = _counts(server)
        for csrf in ({}, {"csrf": "not-the-token"}):
            refused = client.post(path, data={**form, **csrf})
            assert refused.status_code == 403 and "CSRF token is missing or wrong" in refused.text
        assert client.get("/").status_code == 200  # still logged in: logout was refused too
    assert _counts(server) == before


def test_the_api_wants_the_csrf_header_to_open_a_tablet_link(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        registered(client, "P001")
        drive(server, "P001", 1)
        before = _counts(server)
        refused = client.post("/api/v1/participants/P001/tablet-links/1")
        assert refused.status_code == 403 and "X-CSRF-Token" in refused.json()["detail"]
        wrong = client.post("/api/v1/participants/P001/tablet-links/1",
                            headers={"X-CSRF-Token": "nope"})  # fmt: skip
        assert wrong.status_code == 403
        assert _counts(server) == before


def test_an_expired_login_is_refused(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        assert client.get("/api/v1/study").status_code == 200
        with transaction(server.engine) as s:
            s.execute(update(LoginSession).values(expires_at=utcnow() - timedelta(seconds=1)))
        assert client.get("/").headers["location"] == "/login"
        assert client.get("/api/v1/study").status_code == 401

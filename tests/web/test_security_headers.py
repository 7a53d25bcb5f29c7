"""Every HTTP response carries the security headers (hcsf.web.security.SecurityHeaders), and a
route's own value of one of them is kept."""

from __future__ import annotations

import httpx
import pytest

from hcsf.web.app import SECURITY_HEADERS
from hcsf.web.limits import MAX_BODY_BYTES

ANSWER = "/api/v1/tablet/questionnaires/1/answers/x"


@pytest.mark.parametrize(
    ("method", "path", "body", "status"),
    [
        ("GET", "/login", None, 200),  # a page
        ("GET", "/static/style.css", None, 200),  # a static file
        ("GET", "/api/v1/openapi.json", None, 200),  # JSON
        ("GET", "/api/v1/tablet", None, 401),  # a refusal under /api/
        ("GET", "/no/such/page", None, 404),  # the error page
        ("PUT", ANSWER, b"x" * (MAX_BODY_BYTES + 1), 413),  # refused by BodyLimit itself
    ],
    ids=["page", "static", "json", "401", "404", "413"],
)
def test_every_response_carries_the_security_headers(server, method, path, body, status):
    response = httpx.request(method, server.url + path, content=body, timeout=30)
    assert response.status_code == status
    for key, value in SECURITY_HEADERS.items():
        assert response.headers.get_list(key) == [value], key


def test_a_route_that_sets_one_of_them_keeps_its_own(server):
    response = httpx.get(server.url + "/vendor/plotly.min.js", timeout=30)
    if response.status_code == 404:
        pytest.skip("plotly is not installed, so /vendor/plotly.min.js is not served")
    assert response.headers.get_list("cache-control") == ["public, max-age=86400"]
    assert response.headers["x-frame-options"] == "DENY"

"""The JSON API against a real uvicorn server: answers saved tap by tap, retries stored once,
changes audited until the questionnaire is finished, and every bad request a 4xx that says
what is wrong and writes nothing."""

from __future__ import annotations

import uuid
from datetime import timedelta

import httpx
import pytest
from sqlalchemy import func, select, update

from hcsf.store.base import utcnow
from hcsf.store.db import read_only, transaction
from hcsf.store.models import AuditLog
from hcsf.store.session_models import AnswerTap, QuestionnaireFinish, TabletToken
from tests.web.conftest import TIMEOUT_S, csrf_of, log_in
from tests.web.test_tablet import _answers, _items, drive, registered, tablet_link


def tap_id() -> str:
    return uuid.uuid4().hex


def put(tablet: httpx.Client, item: str, rating, answer_id: str | None = None, session: int = 1,
        age_ms: int = 0, device: str | None = None):  # fmt: skip
    """One tap of the tablet's device (or `device`), made `age_ms` before it is sent."""
    body = {"rating": rating, "answer_id": answer_id or tap_id(),
            "device_id": device or tablet.device, "age_ms": age_ms}  # fmt: skip
    return tablet.put(f"/api/v1/tablet/questionnaires/{session}/answers/{item}", json=body)


def _counts(server) -> tuple[int, int, int, int]:
    """Rows of answers, taps, finishes and audit: what a refused request must leave alone."""
    from hcsf.store.session_models import QuestionnaireResponse

    with read_only(server.engine) as s:
        return tuple(
            s.scalar(select(func.count()).select_from(m))
            for m in (QuestionnaireResponse, AnswerTap, QuestionnaireFinish, AuditLog)
        )


@pytest.fixture
def experimenter(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        registered(client, "P001")
        yield client


@pytest.fixture
def tablet(server, experimenter):
    """An API client holding P001's tablet link for session 1 (no login cookie)."""
    drive(server, "P001", 1)
    token = tablet_link(experimenter, "P001", 1).removeprefix("/t/")
    headers = {"Authorization": f"Bearer {token}"}
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S, headers=headers) as client:
        client.token = token
        client.device = client.get("/api/v1/tablet").json()["device_id"]
        yield client


def test_answers_are_saved_tap_by_tap_and_a_reload_resumes_where_it_was(server, tablet):
    items = _items(1)
    for k, item in enumerate(items[:4]):
        saved = put(tablet, item, 1 + k % 5)
        assert saved.status_code == 200, saved.text
        so_far = {i: 1 + j % 5 for j, i in enumerate(items[: k + 1])}
        assert saved.json() == {"item_id": item, "rating": 1 + k % 5, "outcome": "new",
                                "answered": k + 1, "asked": len(items),
                                "answers": so_far}  # fmt: skip
    resumed = tablet.get("/api/v1/tablet").json()  # a reload, or a tablet that lost its page
    assert resumed["answers"] == {item: 1 + k % 5 for k, item in enumerate(items[:4])}
    assert resumed["missing"] == items[4:] and resumed["finished"] is False
    assert [i["id"] for i in resumed["items"]] == items and len(resumed["labels"]) == 5
    for item in items[4:]:
        put(tablet, item, 3)
    done = tablet.post("/api/v1/tablet/questionnaires/1/finish")
    assert done.status_code == 200 and done.json()["finished"] is True
    assert tablet.post("/api/v1/tablet/questionnaires/1/finish").status_code == 200  # no-op
    assert sorted(_answers(server)) == sorted(
        [(1, item, 1 + k % 5) for k, item in enumerate(items[:4])] + [(1, i, 3) for i in items[4:]]
    )
    with read_only(server.engine) as s:
        audited = s.scalars(select(AuditLog).where(AuditLog.action == "questionnaire_answered"))
        assert [(r.actor, r.detail["answers"]) for r in audited] == [("tablet", len(items))]


def test_a_retried_tap_is_stored_once_and_a_late_retry_never_undoes_a_newer_tap(server, tablet):
    item = _items(1)[0]
    first = tap_id()
    assert put(tablet, item, 2, first).json()["outcome"] == "new"
    assert put(tablet, item, 2, first).json()["outcome"] == "repeat"  # the retry of a lost reply
    assert put(tablet, item, 4).json()["outcome"] == "changed"  # the participant changes it
    late = put(tablet, item, 2, first)  # the first tap's retry arrives after the change
    assert late.json() == {"item_id": item, "rating": 4, "outcome": "repeat", "answered": 1,
                           "asked": len(_items(1)), "answers": {item: 4}}  # fmt: skip
    assert _answers(server) == [(1, item, 4)]
    with read_only(server.engine) as s:
        taps = s.scalars(select(AnswerTap).order_by(AnswerTap.tapped_at)).all()
        changes = s.scalars(select(AuditLog).where(AuditLog.action == "answer_changed")).all()
    assert [(t.rating, t.previous_rating) for t in taps] == [(2, None), (4, 2)]
    assert [(c.actor, c.detail["previous"], c.detail["rating"]) for c in changes] == [
        ("tablet", 2, 4)
    ]
    reused = put(tablet, _items(1)[1], 3, first)  # the same id for another answer: a client bug
    assert (
        reused.status_code == 409 and "already used for another answer" in reused.json()["detail"]
    )


def test_finishing_needs_every_item_and_makes_the_answers_final(server, tablet):
    items = _items(1)
    for item in items[:-1]:
        put(tablet, item, 5)
    before = _counts(server)
    refused = tablet.post("/api/v1/tablet/questionnaires/1/finish")
    assert refused.status_code == 409
    assert (
        refused.json()["missing"] == [items[-1]]
        and "1 of 8 items are not answered" in (refused.json()["detail"])
    )
    assert _counts(server) == before
    put(tablet, items[-1], 1)
    assert tablet.post("/api/v1/tablet/questionnaires/1/finish").json()["finished"] is True
    after = _counts(server)
    for rating in (1, 5):  # a change, and the stored rating again: a finished link takes none
        refused = put(tablet, items[0], rating)
        assert refused.status_code == 409
        assert refused.json()["detail"] == (
            "the questionnaire after session 1 is finished: this link takes no more answers "
            "and shows none"
        )
    assert _counts(server) == after
    for read in (
        tablet.get("/api/v1/tablet"),
        tablet.post("/api/v1/tablet/questionnaires/1/finish"),
    ):
        assert read.status_code == 200  # a finished link reads nothing
        assert (read.json()["finished"], read.json()["answers"], read.json()["missing"]) == (
            True, {}, []
        )  # fmt: skip
    assert "Thank you" in httpx.get(f"{server.url}/t/{tablet.token}", timeout=TIMEOUT_S).text


BAD_REQUESTS = [
    # (what, method, path, body or raw bytes, headers, status, words of the message)
    ("unknown item", "PUT", "/1/answers/no_such_item", {"rating": 3}, {}, 404,
     "'no_such_item' is not asked after session 1"),
    ("rating above the scale", "PUT", "/1/answers/ITEM", {"rating": 6}, {}, 422,
     "rating: Input should be less than or equal to 5"),
    ("rating not a number", "PUT", "/1/answers/ITEM", {"rating": "four"}, {}, 422,
     "rating: Input should be a valid integer"),
    ("no answer id", "PUT", "/1/answers/ITEM", {"rating": 3, "answer_id": None}, {}, 422,
     "answer_id"),
    ("a filter item, asked after session 2 only", "PUT", "/1/answers/FILTER", {"rating": 3}, {},
     404, "is not asked after session 1"),
    ("another session", "PUT", "/2/answers/ITEM", {"rating": 3}, {}, 403,
     "is for the questionnaire after session 1, not session 2"),
    ("another session's finish", "POST", "/3/finish", None, {}, 403, "not session 3"),
    ("malformed JSON", "PUT", "/1/answers/ITEM", b'{"rating": 3,', {"content-type":
     "application/json"}, 400, "not valid JSON"),
    ("oversized body", "PUT", "/1/answers/ITEM", b'{"rating": 3, "pad": "' + b"x" * 5000 + b'"}',
     {"content-type": "application/json"}, 413, "over the limit of 4096 bytes"),
    ("no token", "PUT", "/1/answers/ITEM", {"rating": 3}, {"Authorization": ""}, 401,
     "a tablet link's token is needed"),
    ("unknown token", "PUT", "/1/answers/ITEM", {"rating": 3}, {"Authorization": "Bearer nope"},
     401, "this tablet link is not valid"),
    ("a tap made in the future", "PUT", "/1/answers/ITEM", {"rating": 3, "age_ms": -20}, {}, 400,
     "age_ms -20 is negative: a tap cannot be made in the future"),
    ("a tap older than the link", "PUT", "/1/answers/ITEM", {"rating": 3, "age_ms": 86_400_000},
     {}, 400, "age_ms 86400000 puts the tap before its tablet link was opened"),
    ("no tap age", "PUT", "/1/answers/ITEM", {"rating": 3, "age_ms": None}, {}, 422, "age_ms"),
    ("another link's device", "PUT", "/1/answers/ITEM",
     {"rating": 3, "device_id": "d0123456789abcdef.0123456789abcdef"}, {}, 403,
     "is not one of this tablet link's; reload the page"),
    ("not a device id", "PUT", "/1/answers/ITEM", {"rating": 3, "device_id": "ipad-1"}, {}, 403,
     "device_id 'ipad-1' is not a device id"),
]  # fmt: skip


@pytest.mark.parametrize("case", BAD_REQUESTS, ids=[c[0] for c in BAD_REQUESTS])
def test_every_bad_request_is_a_4xx_saying_what_is_wrong_and_writes_nothing(server, tablet, case):
    _what, method, path, body, headers, status, words = case
    item = _items(1)[0]
    filter_item = next(i for i in _items(2) if i not in _items(1))
    path = path.replace("FILTER", filter_item).replace("ITEM", item)
    before = _counts(server)
    if isinstance(body, dict):
        body = {"answer_id": tap_id(), "device_id": tablet.device, "age_ms": 0, **body}
    kwargs = {"content": body} if isinstance(body, bytes) else {"json": body}
    if body is None:
        kwargs = {}
    response = tablet.request(
        method, f"/api/v1/tablet/questionnaires{path}", headers=headers, **kwargs
    )
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/json"
    assert words in response.json()["detail"], response.json()
    assert _counts(server) == before


def test_an_expired_tablet_token_is_refused(server, tablet):
    with transaction(server.engine) as s:
        s.execute(update(TabletToken).values(expires_at=utcnow() - timedelta(seconds=1)))
    refused = put(tablet, _items(1)[0], 3)
    assert refused.status_code == 401 and "has expired" in refused.json()["detail"]
    assert tablet.get("/api/v1/tablet").status_code == 401
    page = httpx.get(f"{server.url}/t/{tablet.token}", timeout=TIMEOUT_S)
    assert page.status_code == 404 and "has expired" in page.text
    assert _answers(server) == []


def test_the_dashboard_reads_and_opens_links_through_the_api(server, experimenter):
    overview = experimenter.get("/api/v1/study").json()
    assert overview["participants"] == 1 and sum(overview["groups"].values()) == 1
    assert [p["code"] for p in experimenter.get("/api/v1/participants").json()] == ["P001"]
    csrf = {"X-CSRF-Token": csrf_of(experimenter)}
    not_due = experimenter.post("/api/v1/participants/P001/tablet-links/1", headers=csrf)
    assert not_due.status_code == 409 and "is not due" in not_due.json()["detail"]
    drive(server, "P001", 1)
    link = experimenter.post("/api/v1/participants/P001/tablet-links/1", headers=csrf)
    assert link.status_code == 201 and link.json()["path"] == f"/t/{link.json()['token']}"
    tablet = {"Authorization": f"Bearer {link.json()['token']}"}
    device = httpx.get(f"{server.url}/api/v1/tablet", headers=tablet, timeout=TIMEOUT_S).json()
    for item in _items(1):
        httpx.put(f"{server.url}/api/v1/tablet/questionnaires/1/answers/{item}", headers=tablet,
                  json={"rating": 4, "answer_id": tap_id(), "device_id": device["device_id"],
                        "age_ms": 0}, timeout=TIMEOUT_S)  # fmt: skip
    answers = experimenter.get("/api/v1/participants/P001/questionnaires/1").json()
    assert answers["answers"] == {i: 4 for i in _items(1)} and answers["finished"] is False
    detail = experimenter.get("/api/v1/participants/P001").json()
    assert [(s["number"], s["answered"], s["finished"]) for s in detail["sessions"]] == [
        (1, len(_items(1)), False), (2, 0, False), (3, 0, False)
    ]  # fmt: skip
    assert experimenter.get("/api/v1/participants/P404").status_code == 404
    assert experimenter.get("/api/v1/participants/P001/questionnaires/9").status_code == 404
    audit = experimenter.get("/api/v1/audit", params={"limit": 3}).json()
    assert len(audit) == 3 and audit[0]["action"] == "tablet_opened"
    schema = experimenter.get("/api/v1/openapi.json").json()
    assert "/api/v1/tablet/questionnaires/{session}/answers/{item_id}" in schema["paths"]
    assert not any(p.startswith(("/t/", "/participants")) for p in schema["paths"])


def test_two_tablets_on_one_link_keep_the_last_tap_by_time_and_see_the_stored_answer(
    server, tablet
):
    """Tablet B's tap made 5 s ago (it was offline) arrives after A's tap made just now: it is
    kept in the history, the stored answer stays A's, and B's reply shows it. B's first tap
    is audited as a second tablet joining the link."""
    item, other = _items(1)[:2]
    with transaction(server.engine) as s:  # the link was opened a minute ago
        s.execute(update(TabletToken).values(created_at=utcnow() - timedelta(minutes=1)))
    device_b = tablet.get("/api/v1/tablet").json()["device_id"]
    assert device_b != tablet.device
    assert put(tablet, item, 4).json()["outcome"] == "new"
    late = put(tablet, item, 2, age_ms=5000, device=device_b)
    assert late.status_code == 200
    assert late.json() == {"item_id": item, "rating": 4, "outcome": "older", "answered": 1,
                           "asked": len(_items(1)), "answers": {item: 4}}  # fmt: skip
    assert _answers(server) == [(1, item, 4)]
    newer = put(tablet, item, 2, device=device_b)  # B taps 2 again, now: the newest tap
    assert (newer.json()["outcome"], newer.json()["rating"]) == ("changed", 2)
    assert put(tablet, other, 1, device=device_b).json()["answers"] == {item: 2, other: 1}
    assert tablet.get("/api/v1/tablet").json()["answers"] == {item: 2, other: 1}
    with read_only(server.engine) as s:
        joined = s.scalars(select(AuditLog).where(AuditLog.action == "tablet_joined")).all()
        taps = s.execute(select(AnswerTap.device_id, AnswerTap.outcome).order_by(AnswerTap.made_at))
        assert [tuple(t) for t in taps] == [
            (device_b, "older"), (tablet.device, "new"), (device_b, "changed"), (device_b, "new")
        ]  # fmt: skip
    assert [(j.detail["device"], j.detail["devices_before"]) for j in joined] == [
        (device_b, [tablet.device])
    ]

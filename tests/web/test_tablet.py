"""The questionnaire tablet against a real uvicorn server: a link per participant and session,
whole pages saved once, nothing lost or duplicated on a resubmit."""

from __future__ import annotations

import re

import httpx
import pytest
from sqlalchemy import func, select

from hcsf.protocol import load_protocol, packaged_protocol_dir
from hcsf.store.db import read_only, transaction
from hcsf.store.models import AuditLog, Study
from hcsf.store.session_models import QuestionnaireResponse
from hcsf.store.sessions import finish_session
from hcsf.study.schedule import start_session
from tests.web.conftest import TIMEOUT_S, csrf_of, hidden, log_in

PROTOCOL = load_protocol(packaged_protocol_dir())


def _items(number: int) -> list[str]:
    session = PROTOCOL.session(number)
    return [i.id for i in PROTOCOL.questionnaire.items_for(session.questionnaire)]


def drive(server, code: str, number: int) -> None:
    """Session `number` of `code`, started and completed through the runner's store interface."""
    with transaction(server.engine) as s:
        study = s.get(Study, PROTOCOL.study.id)
        run = start_session(s, PROTOCOL, study, code, number, "embedded", "alice")
        finish_session(s, run.id, "completed", 600.0, "alice")


def registered(client: httpx.Client, code: str) -> None:
    client.post("/participants", data={"code": code, "skill": "3", "csrf": csrf_of(client)})
    client.post(f"/participants/{code}/assign", data={"csrf": csrf_of(client)})


def tablet_link(client: httpx.Client, code: str, number: int) -> str:
    """Open the tablet link from the participant's page; returns its path /t/TOKEN."""
    path = f"/participants/{code}"
    response = client.post(f"{path}/tablet/{number}", data={"csrf": csrf_of(client, path)})
    assert response.status_code == 303, response.text
    page = client.get(response.headers["location"]).text
    return re.search(r'<a href="(/t/[^"]+)">', page).group(1)


def _answers(server, code: str | None = None) -> list[tuple[int, str, int]]:
    with read_only(server.engine) as s:
        rows = s.scalars(select(QuestionnaireResponse).order_by(QuestionnaireResponse.id))
        return [(r.session, r.item_id, r.rating) for r in rows]


@pytest.fixture
def experimenter(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        registered(client, "P001")
        yield client


def test_a_submitted_page_is_stored_once_even_when_submitted_twice(server, experimenter):
    drive(server, "P001", 1)
    link = tablet_link(experimenter, "P001", 1)
    items = _items(1)
    with httpx.Client(
        base_url=server.url, timeout=TIMEOUT_S
    ) as tablet:  # no login cookie on the tablet
        page = tablet.get(link)
        assert page.status_code == 200
        assert [m for m in re.findall(r'name="([a-z_]+)" value="1"', page.text)] == items
        for label in PROTOCOL.questionnaire.scale.labels:
            assert label in page.text
        for condition in PROTOCOL.conditions:  # nothing reveals the group or names a filter
            assert condition.label not in page.text and condition.code not in page.text.lower()
        form = {item: str(1 + k % 5) for k, item in enumerate(items)}
        form["csrf"] = hidden(page.text, "csrf")
        first = tablet.post(link, data=form)
        second = tablet.post(link, data=form)  # a double tap, or a reload that re-posts
        assert first.status_code == second.status_code == 303
        done = tablet.get(link)
        assert "Thank you" in done.text and "Submit" not in done.text
    assert _answers(server) == [(1, item, 1 + k % 5) for k, item in enumerate(items)]
    with read_only(server.engine) as s:
        audited = s.scalars(
            select(AuditLog).where(AuditLog.action == "questionnaire_answered")
        ).all()
    assert [(r.actor, r.detail["answers"]) for r in audited] == [("tablet", len(items))]
    progress = experimenter.get("/participants/P001").text
    assert f"{len(items)} / {len(items)} ✓" in progress


def test_a_page_without_script_keeps_what_it_has_and_changes_until_finished(server, experimenter):
    drive(server, "P001", 1)
    link = tablet_link(experimenter, "P001", 1)
    items = _items(1)
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as tablet:
        csrf = hidden(tablet.get(link).text, "csrf")
        half = {item: "4" for item in items[:3]}
        response = tablet.post(link, data={**half, "csrf": csrf})
        assert response.status_code == 400 and "Please answer every statement" in response.text
        for item in items[:3]:
            assert f'name="{item}" value="4" checked' in response.text
        assert f'class="item missing" id="item-{items[3]}"' in response.text
        assert _answers(server) == [(1, item, 4) for item in items[:3]]  # nothing given is lost
        reloaded = tablet.get(link).text  # a reload shows what was saved
        assert f'name="{items[0]}" value="4" checked' in reloaded and "Finish" in reloaded
        changed = tablet.post(link, data={**{i: "2" for i in items}, "csrf": csrf})
        assert changed.status_code == 303  # complete: changes kept, questionnaire finished
        again = tablet.post(link, data={**{i: "5" for i in items}, "csrf": csrf})
        assert again.status_code == 409 and "answers are not changed" in again.text
    assert _answers(server) == [(1, item, 2) for item in items]
    with read_only(server.engine) as s:
        changes = s.scalars(select(AuditLog).where(AuditLog.action == "answer_changed")).all()
    assert [(r.detail["item"], r.detail["previous"], r.detail["rating"]) for r in changes] == [
        (item, 4, 2) for item in items[:3]
    ]


def test_a_tablet_link_reaches_only_its_participant_and_session(server, experimenter):
    registered(experimenter, "P002")
    drive(server, "P001", 1)
    drive(server, "P002", 1)
    link = tablet_link(experimenter, "P001", 1)
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as tablet:
        csrf = hidden(tablet.get(link).text, "csrf")
        filter_item = next(i for i in _items(2) if i not in _items(1))
        other_session = tablet.post(
            link, data={filter_item: "3", **{i: "3" for i in _items(1)}, "csrf": csrf}
        )
        assert (
            other_session.status_code == 400
            and "is not asked after session 1" in other_session.text
        )
        bad_rating = tablet.post(link, data={**{i: "7" for i in _items(1)}, "csrf": csrf})
        assert bad_rating.status_code == 400 and "integer 1–5" in bad_rating.text
        no_csrf = tablet.post(link, data={i: "3" for i in _items(1)})
        assert no_csrf.status_code == 403
        unknown = tablet.get("/t/not-a-token")
        assert unknown.status_code == 404 and "not valid" in unknown.text
        assert tablet.get("/participants").status_code == 303  # the dashboard still wants a login
    assert _answers(server) == []


def test_a_tablet_link_is_refused_before_the_session_is_driven(server, experimenter):
    path = "/participants/P001"
    response = experimenter.post(f"{path}/tablet/1", data={"csrf": csrf_of(experimenter, path)})
    assert response.status_code == 400 and "is not due: the session is not started" in response.text
    with read_only(server.engine) as s:
        assert s.scalar(select(func.count()).select_from(QuestionnaireResponse)) == 0


def test_session_two_asks_the_filter_items_too(server, experimenter):
    drive(server, "P001", 1)
    drive(server, "P001", 2)
    link = tablet_link(experimenter, "P001", 2)
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as tablet:
        page = tablet.get(link).text
    assert re.findall(r'name="([a-z_]+)" value="1"', page) == _items(2)
    assert len(_items(2)) == 16 and len(_items(1)) == 8

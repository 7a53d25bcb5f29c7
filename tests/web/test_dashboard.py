"""The dashboard against a real uvicorn server: register, assign, balance, progress, export, audit."""

from __future__ import annotations

import html
import io
import zipfile

import httpx
from sqlalchemy import select

from hcsf.protocol import load_protocol, packaged_protocol_dir
from hcsf.store import audit
from hcsf.store.db import read_only, transaction
from hcsf.store.models import Assignment, AuditLog, Participant
from tests.web.conftest import TIMEOUT_S, csrf_of, log_in


def _register(client: httpx.Client, code: str, skill: int) -> httpx.Response:
    return client.post(
        "/participants", data={"code": code, "skill": str(skill), "csrf": csrf_of(client)}
    )


def test_register_and_assign_through_the_page(server):
    protocol = load_protocol(packaged_protocol_dir())
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        made = _register(client, "P001", 3)
        assert made.status_code == 303
        page = client.get("/participants")
        assert '<a href="/participants/P001">P001</a>' in page.text and "Assign" in page.text
        assigned = client.post("/participants/P001/assign", data={"csrf": csrf_of(client)})
        assert assigned.status_code == 303 and assigned.headers["location"] == "/participants/P001"
        detail = client.get("/participants/P001").text
        assert "not started" in detail and "0 / 8" in detail and "0 / 16" in detail
    with read_only(server.engine) as s:
        person = s.scalars(select(Participant)).one()
        allocation = s.scalars(select(Assignment)).one()
        rows = s.scalars(select(AuditLog).where(AuditLog.action.in_(
            ["participant_added", "assignment"])).order_by(AuditLog.id)).all()  # fmt: skip
    assert (person.code, person.skill) == ("P001", 3)
    assert allocation.arm in protocol.condition_codes and allocation.operator == "alice"
    assert [(r.action, r.actor) for r in rows] == [
        ("participant_added", "alice"),
        ("assignment", "alice"),
    ]
    label = protocol.condition(allocation.arm).label
    assert f"group {label}" in detail


def test_a_bad_code_or_a_duplicate_is_refused_with_its_reason(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        _register(client, "P001", 3)
        duplicate = _register(client, "p001", 2)
        assert duplicate.status_code == 400 and "already registered" in duplicate.text
        email = _register(client, "ann@lab.org", 2)
        assert email.status_code == 400 and "looks like a name or e-mail address" in email.text
        skill = _register(client, "P002", 9)
        assert skill.status_code == 400 and "skill 9 is out of range" in skill.text
        twice = client.post("/participants/P001/assign", data={"csrf": csrf_of(client)})
        again = client.post("/participants/P001/assign", data={"csrf": csrf_of(client)})
        assert twice.status_code == 303 and again.status_code == 400
        assert "already assigned" in again.text
    with read_only(server.engine) as s:
        assert [p.code for p in s.scalars(select(Participant))] == ["P001"]
        assert len(s.scalars(select(Assignment)).all()) == 1


def test_the_balance_table_matches_hcsf_balance(server):
    from hcsf.study.balance import study_balance

    protocol = load_protocol(packaged_protocol_dir())
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        for k, skill in enumerate([1, 2, 3, 4, 5, 2, 3, 4, 1, 5], start=1):
            _register(client, f"P{k:03d}", skill)
            client.post(f"/participants/P{k:03d}/assign", data={"csrf": csrf_of(client)})
        page = client.get("/participants").text
    with read_only(server.engine) as s:
        table = study_balance(s, protocol)
    for group in table.groups:
        assert f"<td>{group.n}</td>" in page
        assert f"{group.mean:.2f}±{group.sd:.2f}" in page
    assert f"F = {table.anova_f:.3f}, p = {table.anova_p:.3f}" in page


def test_the_export_downloads_as_a_zip_of_the_export_folder(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        _register(client, "P001", 3)
        client.post("/participants/P001/assign", data={"csrf": csrf_of(client)})
        assert client.post("/export").status_code == 403  # no CSRF token
        response = client.post("/export", data={"csrf": csrf_of(client, "/export")})
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/zip"
    assert 'filename="hcsf-racing-export-' in response.headers["content-disposition"]
    with zipfile.ZipFile(io.BytesIO(response.content)) as archive:
        names = archive.namelist()
        folder = names[0].split("/")[0]
        participants = archive.read(f"{folder}/participants.csv").decode()
    assert {f"{folder}/study.json", f"{folder}/participants.csv"} <= set(names)
    assert "P001" in participants
    with read_only(server.engine) as s:
        export = s.scalars(select(AuditLog).where(AuditLog.action == "export")).one()
    assert export.actor == "alice" and export.detail["participants"] == 1


def test_the_audit_log_page_lists_the_newest_rows(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        _register(client, "P001", 3)
        page = client.get("/audit").text
    registered = page.index("P001 registered (skill 3) by alice")
    assert registered < page.index("alice created the study") < page.index("alice logged in")


def test_every_dashboard_page_needs_a_login(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        for path in ("/", "/participants", "/participants/P001", "/export", "/audit"):
            response = client.get(path)
            assert response.status_code == 303 and response.headers["location"] == "/login", path
        for path in ("/participants", "/participants/P001/assign", "/export", "/logout"):
            assert client.post(path, data={"csrf": "x"}).status_code == 303, path


def test_an_unknown_participant_is_a_404_page_with_the_navigation(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        _register(client, "P001", 3)
        page = client.get("/participants/P404")
        near = client.get("/participants/p001")
    text, near_text = html.unescape(page.text), html.unescape(near.text)
    assert page.status_code == 404 and "no participant 'P404'" in text
    assert '<a href="/participants">Participants</a>' in text and "Log out" in text
    assert near.status_code == 404 and "did you mean 'P001'?" in near_text


def test_the_board_and_the_audit_refuse_a_bad_filter_in_one_line(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        _register(client, "P001", 3)
        board = client.get("/participants", params={"show": "late"})
        day = client.get("/audit", params={"day": "22/12/2026"})
        who = client.get("/audit", params={"code": "P404"})
    board_text, day_text, who_text = (html.unescape(r.text) for r in (board, day, who))
    assert board.status_code == 400 and "board filter 'late' is not one of" in board_text
    assert 'href="/participants/P001"' in board.text  # the whole board still shown
    assert day.status_code == 400 and "day '22/12/2026' is not a date like" in day_text
    assert who.status_code == 400 and "no participant 'P404'" in who_text


def test_the_audit_pages_hold_100_rows_each(server):
    with transaction(server.engine) as s:
        for k in range(230):
            audit.record(s, "login", f"user{k:03d}")
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        first = client.get("/audit").text
        third = client.get("/audit", params={"kind": "login", "page": 3}).text
    assert first.count('<td class="sentence">') == 100 and 'rel="next"' in first
    assert "alice logged in" in first and "user229 logged in" in first
    assert third.count('<td class="sentence">') == 31 and 'rel="next"' not in third
    assert "user000 logged in" in third and 'href="/audit?kind=login&amp;page=2"' in third

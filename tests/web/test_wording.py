"""The dashboard in the experimenter's words, against a real uvicorn server and SQLite file:
commands, doc paths and fingerprints only in the "For the command line" aside, the groups by
the protocol's labels ("Unassisted", never "None"), the drive view in the navigation, and a
404 page with the navigation for every participant route given an unknown code."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import httpx
import pytest
from sqlalchemy import func, select

from hcsf.protocol import load_protocol, packaged_protocol_dir
from hcsf.services.participants import assign
from hcsf.store.accounts import add_experimenter
from hcsf.store.db import make_engine, read_only, transaction
from hcsf.store.models import Assignment, AuditLog, Participant
from hcsf.store.session_models import TabletToken
from tests.web.conftest import PASSWORD, TIMEOUT_S, csrf_of, log_in, serve
from tests.web.test_tablet import PROTOCOL, drive

PAGES = ["/", "/participants", "/participants/P001", "/live", "/audit", "/report", "/export",
         "/drive/status", "/drive/calibrate"]  # fmt: skip
ASIDE = re.compile(r'<details class="cli">.*?</details>', re.S)
FOLDED = re.compile(r"<details\b.*?</details>", re.S)
"""The command-line aside and the audit's raw rows: shown only when the experimenter asks."""


def _visible(page: str) -> str:
    """The words a page shows until something is unfolded (tags and their attributes gone)."""
    text = re.sub(r"<[^>]+>", " ", FOLDED.sub(" ", page))
    return re.sub(r"\s+", " ", text)


def _with_participants(server, client: httpx.Client) -> None:
    """P001 in the group without a filter with session 1 driven, P002 registered only."""
    log_in(client)
    for code in ("P001", "P002"):
        client.post("/participants", data={"code": code, "skill": "3", "csrf": csrf_of(client)})
    assign(server.engine, PROTOCOL, "P001", "alice", arm="unassisted", reason="wording test")
    drive(server, "P001", 1)


@pytest.fixture
def client(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as c:
        _with_participants(server, c)
        yield c


def test_every_page_speaks_the_experimenters_language(client):
    for path in PAGES:
        page = client.get(path)
        assert page.status_code == 200, (path, page.text)
        shown = _visible(page.text)
        assert not re.search(r"\bhcsf [a-z]", shown), (path, shown)  # no command outside the aside
        assert not re.search(r"docs/|\.md\b", shown), (path, shown)  # no doc path either
        assert not re.search(r"\b[0-9a-f]{12,}\b", shown), (path, shown)  # no fingerprint or state
        assert "Group None" not in shown and not re.search(r"\bNone\b", shown), (path, shown)
        nav = page.text.split("</nav>")[0]
        assert 'href="/drive"' in nav and 'href="/drive/calibrate"' in nav, path  # the rig too


def test_the_commands_and_fingerprints_wait_in_the_aside(client):
    report = client.get("/report").text
    aside = ASIDE.search(report).group(0)
    assert "For the command line" in aside and "hcsf analyze --from-db" in aside
    state = re.search(r'<code id="report-state">([0-9a-f]{16})</code>', aside).group(1)
    assert state not in _visible(report)
    assert "Make the report of the current data" in report  # none made yet
    export = client.get("/export").text
    assert "hcsf export" in ASIDE.search(export).group(0) and "docs/data-format.md" in export
    overview = client.get("/").text
    assert "protocol fingerprint" in ASIDE.search(overview).group(0)


def test_the_group_without_a_filter_is_unassisted_wherever_it_is_named(client):
    assert PROTOCOL.condition("unassisted").label == "Unassisted"
    board = client.get("/participants").text
    row = board.split('data-code="P001"')[1].split("</tr>")[0]
    assert "<td>Unassisted</td>" in row
    assert "<th>Unassisted</th>" in board.split('id="balance"')[1]  # Table I's column
    assert "group Unassisted" in client.get("/participants/P001").text
    assert "<th>Unassisted group</th><td>1</td>" in client.get("/").text
    sentences = _visible(client.get("/audit", params={"code": "P001"}).text)
    assert "P001 moved by hand to Unassisted" in sentences
    assert "session 1 started (Unassisted)" in sentences


def test_the_labels_come_from_the_protocol_not_the_code(db_url, tmp_path: Path):
    lab = tmp_path / "protocol"
    shutil.copytree(packaged_protocol_dir(), lab)
    toml = lab / "protocol.toml"
    toml.write_text(toml.read_text().replace('label = "Unassisted"', 'label = "No filter"'))
    engine = make_engine(db_url)
    with transaction(engine) as s:
        add_experimenter(s, "alice", PASSWORD, "tester", "Alice A.")
    engine.dispose()
    for server in serve(db_url, protocol_dir=lab):
        with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as c:
            log_in(c)
            c.post("/participants", data={"code": "P001", "skill": "3", "csrf": csrf_of(c)})
            assign(server.engine, load_protocol(lab), "P001", "alice", arm="unassisted",
                   reason="a lab's label")  # fmt: skip
            assert "group No filter" in c.get("/participants/P001").text
            assert "<th>No filter group</th>" in c.get("/").text
            assert "Unassisted" not in _visible(c.get("/participants").text)


def _counts(server) -> tuple[int, int, int, int]:
    with read_only(server.engine) as s:
        return tuple(s.scalar(select(func.count()).select_from(m))
                     for m in (Participant, Assignment, TabletToken, AuditLog))  # fmt: skip


NOWHERE = [
    ("GET", "/participants/P404"),
    ("POST", "/participants/P404/assign"),
    ("POST", "/participants/P404/tablet/1"),
    ("POST", "/participants/P404/sessions/1/start"),
    ("GET", "/participants/P001/no-such-page"),
]


def test_an_unknown_participant_is_a_404_page_with_the_navigation(server, client):
    before = _counts(server)
    for method, path in NOWHERE:
        data = {"csrf": csrf_of(client), "driver": "person"} if method == "POST" else None
        page = client.request(method, path, data=data)
        assert page.status_code == 404, (path, page.text)
        assert "<h1>Not found</h1>" in page.text
        assert '<a href="/participants">' in page.text.split("</nav>")[0]  # the navigation
        assert 'action="/logout"' in page.text  # still logged in, and it shows
        if "P404" in path:
            assert "no participant &#39;P404&#39;" in page.text  # the store's message, escaped
    assert _counts(server) == before  # nothing written, nothing lost


def test_a_case_slip_in_a_code_is_a_404_naming_the_right_one(client):
    page = client.post("/participants/p001/tablet/1", data={"csrf": csrf_of(client)})
    assert page.status_code == 404 and "P001" in page.text


def test_a_tablet_link_refused_is_said_on_the_participants_page(server, client):
    before = _counts(server)
    page = client.post("/participants/P001/tablet/2", data={"csrf": csrf_of(client)})
    assert page.status_code == 400
    assert "<h1>Participant P001</h1>" in page.text and 'id="participant-error"' in page.text
    assert "is not due" in page.text and 'id="progress"' in page.text  # the page, not a dead end
    unknown = client.post("/participants/P001/tablet/9", data={"csrf": csrf_of(client)})
    assert unknown.status_code == 400 and "<h1>Participant P001</h1>" in unknown.text
    assert _counts(server) == before


def test_a_404_without_a_login_shows_no_navigation(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as anonymous:
        assert anonymous.get("/participants/P404").status_code == 303  # the login first
        page = anonymous.get("/no-such-page")
        assert page.status_code == 404 and "<nav>" not in page.text

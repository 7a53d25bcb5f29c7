"""The study-day board, the tablet handover's QR code and the audit filters in a real headless
Chromium (Debian's, through Playwright) against a real uvicorn server and SQLite file, at the
dashboard's 1400 × 900; screenshots land in out/web/."""

from __future__ import annotations

import io

import httpx
import pytest
import zxingcpp
from PIL import Image

from hcsf.store.answers import finish_questionnaire, save_answer
from hcsf.store.db import transaction
from hcsf.store.models import Study
from hcsf.store.run_lock import RunLock
from hcsf.store.sessions import finish_session
from hcsf.study.schedule import start_session
from tests.web.conftest import PASSWORD, TIMEOUT_S, log_in
from tests.web.test_browser import ARTIFACTS, browser  # noqa: F401 (the fixture)
from tests.web.test_tablet import PROTOCOL, drive, registered

pytestmark = pytest.mark.slow  # a browser, and pages that refresh themselves every 5–10 s
SCREEN = {"width": 1400, "height": 900}


def _logged_in_page(browser, server):  # noqa: F811
    page = browser.new_page(viewport=SCREEN)
    page.goto(server.url + "/login")
    page.fill("input[name=username]", "alice")
    page.fill("input[name=password]", PASSWORD)
    page.click("button[type=submit]")
    page.wait_for_selector("text=Participants registered")
    return page


def _rows(page) -> list[str]:
    return page.locator("#participants tbody tr[data-code]").evaluate_all(
        "rows => rows.map(r => r.dataset.code)"
    )


def _shot(page, name: str) -> None:
    """The page as the experimenter sees it, 1400 × 900 (docs/study-day.md shows these)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / name))
    assert Image.open(ARTIFACTS / name).size == (SCREEN["width"], SCREEN["height"])


def _open_run(server, code: str, number: int) -> int:
    with transaction(server.engine) as s:
        return start_session(s, PROTOCOL, s.get(Study, PROTOCOL.study.id), code, number,
                             "embedded", "alice").id  # fmt: skip


def _finish_questionnaire(server, code: str, number: int) -> None:
    items = PROTOCOL.questionnaire.items_for(PROTOCOL.session(number).questionnaire)
    with transaction(server.engine) as s:
        for item in items:
            save_answer(s, PROTOCOL, PROTOCOL.study.id, code, number, item.id, 4, None, "tablet")
        finish_questionnaire(s, PROTOCOL, PROTOCOL.study.id, code, number, "tablet")


def test_the_board_shows_who_waits_filters_them_and_follows_a_running_session(server, browser):  # noqa: F811
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        for code in ("P001", "P002", "P003"):
            registered(client, code)
    drive(server, "P002", 1)
    run_id = _open_run(server, "P003", 1)
    runner = RunLock(server.engine, run_id)  # held as the runner holds it: not an orphan
    assert runner.acquire()
    try:
        page = _logged_in_page(browser, server)
        page.click("nav a:has-text('Participants')")
        assert _rows(page) == ["P001", "P002", "P003"]
        p3 = page.locator("tr[data-code=P003]")
        assert p3.locator("td[data-session='1'] .state").inner_text() == "running"
        assert p3.locator("a[data-action=watch]").get_attribute("href") == "/live"
        p2 = page.locator("tr[data-code=P002]")
        assert p2.locator("td[data-session='1']").inner_text().startswith("completed · 600 s")
        assert "questionnaire 0 / 8" in p2.locator("td[data-session='1']").inner_text()
        assert p2.locator("td[data-session='2'] .state").inner_text() == "due"
        assert p2.locator("button[data-action=tablet]").inner_text() == "Open tablet (session 1)"
        assert page.locator("meta[http-equiv=refresh]").get_attribute("content") == "5"
        _shot(page, "board-running.png")
        page.click("#board-filters a:has-text('running')")
        assert _rows(page) == ["P003"]
        with transaction(server.engine) as s:
            finish_session(s, run_id, "completed", 42.0, "alice")
        page.wait_for_selector("text=No participant is running.", timeout=20_000)  # it refreshed
        assert page.locator("meta[http-equiv=refresh]").count() == 0
    finally:
        runner.release()
    page.click("#board-filters a:has-text('waiting')")
    assert _rows(page) == ["P001", "P002", "P003"]
    _finish_questionnaire(server, "P002", 1)
    page.reload()
    assert page.locator("tr[data-code=P002] button").inner_text() == "Start session 2"
    assert page.locator("tr[data-code=P003] button").inner_text() == "Open tablet (session 1)"
    _shot(page, "board-waiting.png")
    page.click("tr[data-code=P003] button[data-action=tablet]")
    page.wait_for_selector("#tablet-qr svg")
    assert page.url.startswith(f"{server.url}/participants/P003?tablet=")


def test_the_tablet_qr_code_decodes_to_the_link_and_goes_when_the_questionnaire_is_done(
    server,
    browser,  # noqa: F811
):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        registered(client, "P001")
    drive(server, "P001", 1)
    page = _logged_in_page(browser, server)
    page.goto(server.url + "/participants/P001")
    page.click("#progress button:has-text('Open tablet link')")
    page.wait_for_selector("#tablet-qr svg")
    link = page.locator("#tablet-url").inner_text()
    assert link.startswith(f"{server.url}/t/") and page.url.endswith("&session=1")
    _shot(page, "participant-tablet-qr.png")
    png = page.locator("#tablet-qr svg").screenshot()
    decoded = zxingcpp.read_barcodes(Image.open(io.BytesIO(png)).convert("L"))
    assert [(d.format, d.text) for d in decoded] == [(zxingcpp.BarcodeFormat.QRCode, link)]
    tablet = browser.new_page(viewport={"width": 820, "height": 1180})
    tablet.goto(decoded[0].text)  # the scanned link opens the questionnaire
    tablet.wait_for_selector("form")
    _finish_questionnaire(server, "P001", 1)
    page.wait_for_selector("#tablet-done", timeout=25_000)  # the page refreshed by itself
    assert page.locator("#tablet-qr").count() == 0 and page.locator("#tablet-url").count() == 0
    _shot(page, "participant-tablet-done.png")


def test_the_audit_reads_as_sentences_and_filters_by_kind_participant_and_day(server, browser):  # noqa: F811
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        for code in ("P001", "P002"):
            registered(client, code)
    page = _logged_in_page(browser, server)
    page.click("nav a:has-text('Audit log')")
    sentences = page.locator("#audit td.sentence").all_inner_texts()
    assert sentences[0] == "alice logged in"  # this browser's login, the newest
    assert sentences[1].startswith("P002 assigned to ")
    assert sentences[-1] == "tester added the account alice"
    page.select_option("#audit-filters select[name=kind]", "assignment")
    page.click("#audit-filters button")
    kinds = page.locator("#audit tbody tr").evaluate_all("rows => rows.map(r => r.dataset.kind)")
    assert kinds == ["assignment", "assignment"]
    page.fill("#audit-filters input[name=code]", "P001")
    page.click("#audit-filters button")
    only = page.locator("#audit td.sentence").all_inner_texts()
    assert len(only) == 1 and only[0].startswith("P001 assigned to ")
    assert "(allocation 1)" in only[0]
    page.click("#audit details summary")
    raw = page.locator("#audit details dl").inner_text()
    assert "allocation_number" in raw and "probabilities" in raw
    _shot(page, "audit-filtered.png")
    page.fill("#audit-filters input[name=code]", "")
    page.select_option("#audit-filters select[name=kind]", "")
    page.fill("#audit-filters input[name=day]", "2020-01-02")
    page.click("#audit-filters button")
    assert page.locator("text=Nothing in the log under these filters.").count() == 1
    assert "day=2020-01-02" in page.url

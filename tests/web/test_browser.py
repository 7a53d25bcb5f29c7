"""A real headless Chromium (Debian's, through Playwright) on a tablet-sized viewport."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from tests.web.conftest import TIMEOUT_S, log_in
from tests.web.test_tablet import PROTOCOL, _answers, _items, drive, registered, tablet_link

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--no-first-run"]  # fmt: skip
ARTIFACTS = Path(__file__).resolve().parents[2] / "out" / "web"
TABLET = {"width": 820, "height": 1180}  # a 10.9-inch tablet, portrait, in CSS pixels


@pytest.fixture
def browser():
    assert CHROMIUM.exists(), "Debian's chromium is needed at /usr/bin/chromium (make system-deps)"
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=str(CHROMIUM), args=FLAGS)
        yield chromium
        chromium.close()


def _saved(server, count: int, timeout_s: float = 20.0) -> list[tuple[int, str, int]]:
    """The stored answers once `count` of them are in (the taps are saved in the background)."""
    import time

    deadline = time.monotonic() + timeout_s
    while len(answers := _answers(server)) < count and time.monotonic() < deadline:
        time.sleep(0.05)
    return answers


def test_a_participant_fills_the_questionnaire_tap_by_tap_with_a_reload_half_way(server, browser):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as experimenter:
        log_in(experimenter)
        registered(experimenter, "P001")
        drive(server, "P001", 1)
        link = tablet_link(experimenter, "P001", 1)
    items = _items(1)
    labels = PROTOCOL.questionnaire.scale.labels
    page = browser.new_page(viewport=TABLET, has_touch=True, is_mobile=True)
    page.goto(server.url + link)
    first = page.locator(f"#item-{items[0]} .choice span").first
    box = first.bounding_box()
    assert box["height"] >= 56 and box["width"] >= 100, box  # touch-sized targets
    half = len(items) // 2
    for k, item in enumerate(items[:half]):
        fieldset = page.locator(f"#item-{item}")
        text = next(i.text for i in PROTOCOL.questionnaire.items if i.id == item)
        assert text in fieldset.locator("legend").inner_text()  # negated items shown as written
        fieldset.locator(".choice span").get_by_text(labels[k % 5], exact=True).tap()
    page.locator(f"#item-{items[0]} .choice span").get_by_text(labels[4], exact=True).tap()
    page.wait_for_selector(f"#item-{items[0]}.stored")
    stored = _saved(server, half)  # each tap saved at once, the change included
    assert sorted(stored) == sorted(
        [(1, items[0], 5)] + [(1, item, 1 + k % 5) for k, item in enumerate(items[1:half], 1)]
    )
    page.click("button.submit")  # Finish half-way: refused, the missing ones marked
    page.wait_for_selector(f"#item-{items[half]}.missing")
    assert "Please answer every statement" in page.inner_text("#save-status")
    page.reload()  # a reload (or a closed tab reopened) resumes where it was
    for k, item in enumerate(items[:half]):
        chosen = page.locator(f"#item-{item} input:checked").get_attribute("value")
        assert chosen == ("5" if k == 0 else str(1 + k % 5))
    for k, item in enumerate(items[half:], half):
        page.locator(f"#item-{item} .choice span").get_by_text(labels[k % 5], exact=True).tap()
    page.wait_for_selector(f"#item-{items[-1]}.stored")
    assert "All answers saved" in page.inner_text("#save-status")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "tablet-questionnaire.png"), full_page=True)
    page.click("button.submit")
    page.wait_for_selector(".done")
    assert "Thank you" in page.inner_text("h1")
    page.screenshot(path=str(ARTIFACTS / "tablet-done.png"))
    page.reload()
    assert "Thank you" in page.inner_text("h1")
    expected = [(1, items[0], 5)] + [(1, item, 1 + k % 5) for k, item in enumerate(items[1:], 1)]
    assert sorted(_answers(server)) == sorted(expected)
    dashboard = browser.new_page(viewport={"width": 1280, "height": 800})
    dashboard.goto(server.url + "/login")
    dashboard.fill("input[name=username]", "alice")
    dashboard.fill("input[name=password]", "correct horse battery")
    dashboard.click("button[type=submit]")
    dashboard.goto(server.url + "/participants/P001")
    row = dashboard.locator("#progress tbody tr").first.inner_text()
    assert f"{len(items)} / {len(items)} ✓" in row  # finished, seen on the dashboard
    dashboard.screenshot(path=str(ARTIFACTS / "dashboard-questionnaire-done.png"), full_page=True)


def test_a_tap_made_offline_is_kept_and_sent_when_the_connection_is_back(server, browser):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as experimenter:
        log_in(experimenter)
        registered(experimenter, "P001")
        drive(server, "P001", 1)
        link = tablet_link(experimenter, "P001", 1)
    items = _items(1)
    labels = PROTOCOL.questionnaire.scale.labels
    context = browser.new_context(viewport=TABLET, has_touch=True, is_mobile=True)
    page = context.new_page()
    page.goto(server.url + link)
    context.set_offline(True)  # the Wi-Fi drops
    page.locator(f"#item-{items[0]} .choice span").get_by_text(labels[2], exact=True).tap()
    page.wait_for_selector("#save-status.offline")
    assert _answers(server) == []
    page.close()  # the tab is closed before the connection is back
    context.set_offline(False)
    page = context.new_page()
    page.goto(server.url + link)  # reopened: the kept tap is sent
    page.wait_for_selector(f"#item-{items[0]}.stored")
    assert _saved(server, 1) == [(1, items[0], 3)]
    context.close()


def test_the_dashboard_logs_in_and_out_in_a_browser(server, browser):
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.goto(server.url + "/")
    page.fill("input[name=username]", "alice")
    page.fill("input[name=password]", "correct horse battery")
    page.click("button[type=submit]")
    page.wait_for_selector("text=Participants registered")
    page.click("nav a:has-text('Participants')")
    page.fill("input[name=code]", "P001")
    page.select_option("select[name=skill]", "4")
    page.click("form.row button")
    page.click("#participants button:has-text('Assign')")
    page.wait_for_selector("#progress")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "dashboard-participant.png"), full_page=True)
    cookie = next(c for c in page.context.cookies() if c["name"] == "hcsf_login")
    assert cookie["httpOnly"] and cookie["sameSite"] == "Strict"
    assert page.evaluate("document.cookie") == ""  # no script can read the login
    page.click("header button:has-text('Log out')")
    page.wait_for_selector("input[name=password]")

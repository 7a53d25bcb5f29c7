"""The replay page in a real headless Chromium (Debian's, through Playwright) against a real
uvicorn server and SQLite file, at the dashboard's 1400 × 900: reached from the participant's
page, scrubbed to a failure (the scene and the plots' cursor on the same tick), played, with a
second run overlaid; a scrub into a window held back at the network drawn from the few seconds
around it; an unknown run is a 404 page with the navigation. The screenshot lands in
out/web/replay.png."""

from __future__ import annotations

import time

import pytest

from tests.web.replay_run import append_steps, open_recording, participant, record_run
from tests.web.test_board_browser import SCREEN, _logged_in_page, _shot
from tests.web.test_browser import browser  # noqa: F401 (the fixture)
from tests.web.test_tablet import PROTOCOL

pytestmark = pytest.mark.slow  # a browser, WebGL in software and plotly
STEPS = 2400  # two windows
FAILURE = 2100


def until(page, condition: str, timeout_s: float = 20.0) -> None:
    """Poll ``condition`` in the page (wait_for_function would need 'unsafe-eval': the CSP says
    no); failing, say what the page said."""
    deadline = time.monotonic() + timeout_s
    while not page.evaluate(condition):
        said = page.evaluate("[window.hcsfReplay && hcsfReplay.error, "
                             "document.getElementById('replay-loading').textContent]")  # fmt: skip
        assert time.monotonic() < deadline, f"not within {timeout_s} s: {condition}; {said}"
        time.sleep(0.05)


def _errors(page) -> list[str]:
    found: list[str] = []
    page.on("pageerror", lambda e: found.append(str(e)))
    page.on("console", lambda m: found.append(m.text) if m.type == "error" else None)
    return found


def _ready(page) -> None:
    until(page, "window.hcsfReplay && hcsfReplay.allLoaded && hcsfReplay.plotsReady "
                 "&& hcsfReplay.mapReady", 60)  # fmt: skip


def test_scrubbing_to_a_failure_shows_the_same_tick_in_the_scene_and_the_plots(server, browser):  # noqa: F811
    participant(server.engine, PROTOCOL, "P001")
    first = record_run(server.engine, PROTOCOL, "P001", 1, STEPS, failure_at=FAILURE)
    page = _logged_in_page(browser, server)
    errors = _errors(page)
    page.goto(f"{server.url}/participants/P001")
    page.click("a[data-action=replay]")
    page.wait_for_url(f"**/sessions/{first}/replay")
    until(page, "window.hcsfReplay && hcsfReplay.firstFrameMs !== null", 30)
    assert page.locator("#replay-scene").get_attribute("data-tick") == "0"
    _ready(page)
    failure = page.locator("#replay-events button[data-kind=out_of_track]")
    assert failure.count() == 1 and failure.get_attribute("data-step") == str(FAILURE)
    failure.click()
    until(page, f"window.hcsfReplay.cursorTick === {FAILURE}")
    scene, plots = page.locator("#replay-scene"), page.locator("#replay-plots")
    assert (
        scene.get_attribute("data-tick") == plots.get_attribute("data-cursor-tick") == str(FAILURE)
    )
    assert scene.get_attribute("data-t") == plots.get_attribute("data-cursor-t")
    assert float(page.locator("#replay-readout").get_attribute("data-margin")) < 0
    cursor = page.locator("#replay-cursor")
    assert cursor.is_visible() and cursor.get_attribute("data-tick") == str(FAILURE)
    box, chart = cursor.bounding_box(), plots.bounding_box()
    share = FAILURE / (STEPS - 1)  # the time axis spans the run: the cursor stands at its share
    assert abs((box["x"] - chart["x"] - 62) / (chart["width"] - 72) - share) < 0.03
    assert page.locator("#replay-timeline").input_value() == str(FAILURE)
    _shot_at(page, "replay.png")
    page.locator("#replay-timeline").fill("300")  # a drag of the timeline's thumb
    until(page, "window.hcsfReplay.cursorTick === 300")
    assert scene.get_attribute("data-tick") == "300"
    page.select_option("#replay-speed", "4")
    page.click("#replay-play")
    until(page, "window.hcsfReplay.shownTick > 330")
    page.click("#replay-play")
    assert page.locator("#replay-play").inner_text() == "Play"
    stopped = int(scene.get_attribute("data-tick"))
    assert 330 < stopped < FAILURE
    until(page, f"window.hcsfReplay.cursorTick === {stopped}")  # pausing puts the cursor there
    assert errors == []


def _shot_at(page, name: str) -> None:
    page.set_viewport_size(SCREEN)
    _shot(page, name)


def test_a_second_run_is_overlaid_and_an_unknown_run_is_a_404_page_with_navigation(server, browser):  # noqa: F811
    participant(server.engine, PROTOCOL, "P001")
    first = record_run(server.engine, PROTOCOL, "P001", 1, 600)
    third = record_run(server.engine, PROTOCOL, "P001", 2, 900, failure_at=400)
    page = _logged_in_page(browser, server)
    errors = _errors(page)
    page.goto(f"{server.url}/sessions/{first}/replay?with={third}")
    _ready(page)
    assert page.locator("#replay-with").get_attribute("data-run") == str(third)
    names = page.evaluate("document.getElementById('replay-plots').data.map(t => t.name)")
    assert f"speed (km/h) (run {third})" in names
    page.evaluate("window.hcsfReplay.seek(500)")
    until(page, "window.hcsfReplay.cursorTick === 500")
    _shot(page, "replay-overlay.png")
    assert errors == []
    missing = page.goto(f"{server.url}/sessions/{third + 50}/replay")
    assert missing.status == 404
    assert page.locator("nav a:has-text('Participants')").count() == 1
    assert f"no recorded run {third + 50}" in page.locator("p.error").inner_text()


def test_a_run_still_running_shows_what_is_recorded_and_then_what_follows(server, browser):  # noqa: F811
    participant(server.engine, PROTOCOL, "P001")
    run_id, lock = open_recording(server.engine, PROTOCOL, "P001", 1, 300)
    try:
        page = _logged_in_page(browser, server)
        errors = _errors(page)
        page.goto(f"{server.url}/sessions/{run_id}/replay")
        until(page, "window.hcsfReplay && hcsfReplay.allLoaded", 60)
        assert page.locator("#replay-head").get_attribute("data-status") == "running"
        assert page.locator("#replay-timeline").get_attribute("max") == "299"
        append_steps(server.engine, PROTOCOL, run_id, 300, 300)
        until(page, "document.getElementById('replay-timeline').max === '599'", 30)
        page.evaluate("window.hcsfReplay.seek(550)")
        until(page, "window.hcsfReplay.shownTick === 550")
        assert errors == []
    finally:
        lock.release()


def test_a_scrub_to_a_part_not_loaded_shows_its_tick_before_the_window_arrives(server, browser):  # noqa: F811
    # Three windows; the third (ticks 1800–2699) is held back at the network until released, so
    # the scrub to 2000 can only be drawn from the few seconds it asks for first.
    participant(server.engine, PROTOCOL, "P001")
    run_id = record_run(server.engine, PROTOCOL, "P001", 1, 2700, failure_at=2000)
    page = _logged_in_page(browser, server)
    errors = _errors(page)
    asked, held = [], []

    def steps(route) -> None:
        url = route.request.url
        asked.append(url.split("?")[1])
        if "from=1800&to=2700" in url:
            held.append(route)
        else:
            route.continue_()

    page.route("**/api/v1/sessions/*/steps?*", steps)
    page.goto(f"{server.url}/sessions/{run_id}/replay")
    until(page, "window.hcsfReplay && hcsfReplay.firstFrameMs !== null", 30)
    assert asked[0] == "from=0&to=90"  # the first frame waits for three seconds, not a window
    page.evaluate("void hcsfReplay.seek(2000)")
    until(page, "window.hcsfReplay.shownTick === 2000")
    assert page.evaluate("hcsfReplay.main.loaded.has(2)") is False
    assert "from=1955&to=2046" in asked  # 45 ticks each side of the scrub
    scene, readout = page.locator("#replay-scene"), page.locator("#replay-readout")
    assert scene.get_attribute("data-tick") == readout.get_attribute("data-tick") == "2000"
    assert scene.get_attribute("data-t") == f"{2000 / 30:.3f}"
    assert float(readout.get_attribute("data-margin")) < 0  # the failure's tick, drawn
    assert page.locator("#replay-timeline").input_value() == "2000"
    until(page, "window.hcsfReplay.main.pending.has(2)")  # and then its window was asked for
    for route in held:
        route.continue_()
    _ready(page)
    page.evaluate("hcsfReplay.seek(2000)")
    until(page, "window.hcsfReplay.cursorTick === 2000")
    assert page.locator("#replay-plots").get_attribute("data-cursor-t") == f"{2000 / 30:.3f}"
    assert errors == []

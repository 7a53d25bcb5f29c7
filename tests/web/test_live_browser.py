"""The live page in a real headless Chromium: it draws its five charts while a session runs."""

from __future__ import annotations

import time

from tests.web.conftest import PASSWORD
from tests.web.test_browser import ARTIFACTS, browser  # noqa: F401 - the fixture
from tests.web.test_live_routes import PREPARE_S, live_server  # noqa: F401 - the fixture

TRACES = 5  # speed, margin g, V(x), interventions, I.M.


def _until_drawn(page, draws: int, problems: list[str]) -> None:
    """Poll the page's own counter (wait_for_function would need 'unsafe-eval': the CSP says no)."""
    deadline = time.monotonic() + PREPARE_S
    while page.evaluate("window.hcsfLive ? window.hcsfLive.draws : 0") < draws:
        seen = page.evaluate(
            "window.hcsfLive && [hcsfLive.messages, hcsfLive.draws, hcsfLive.state]"
        )
        assert time.monotonic() < deadline, f"the live page drew no charts: {seen} {problems}"
        time.sleep(0.1)


def test_the_live_page_draws_its_charts_while_a_session_runs(live_server, browser):  # noqa: F811
    page = browser.new_page(viewport={"width": 1280, "height": 1100})
    page.set_default_timeout(PREPARE_S * 1000)  # the first start imports torch: slow when busy
    problems: list[str] = []
    page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(str(e)))
    page.goto(live_server.url + "/login")
    page.fill("input[name=username]", "alice")
    page.fill("input[name=password]", PASSWORD)
    page.click("button[type=submit]")
    page.goto(live_server.url + "/participants/P001")
    page.select_option("#start-session select[name=driver]", "synthetic")
    page.click("#start-session button")
    page.wait_for_url("**/live")
    _until_drawn(page, 20, problems)
    lines = page.eval_on_selector_all(
        "#live-chart .scatterlayer .trace path.js-line", "els => els.map(e => e.getAttribute('d'))"
    )
    assert len(lines) == TRACES and all(d and d.startswith("M") for d in lines), lines
    points = page.evaluate("document.getElementById('live-chart').data.map(t => t.x.length)")
    assert len(points) == TRACES and min(points) > 30, points  # each chart holds the stream
    stats = page.evaluate("window.hcsfLive")
    stats.pop("lags")
    assert stats["state"]["status"] == "running" and stats["frames"] > 30
    assert page.text_content("#live-status") == "running"
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "live-session.png"), full_page=True)
    page.fill("#form-abort input[name=reason]", "browser test over")
    page.click("#form-abort button")
    page.wait_for_selector("#live-status.run-status-aborted")
    assert "browser test over" in page.inner_text("#live-message")
    assert problems == []  # no script error, no Content-Security-Policy refusal

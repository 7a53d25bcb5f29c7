"""Two tablets on one link, in real headless Chromium (two browser contexts: two devices with
their own storage and clocks), against a real uvicorn server: the last tap by time wins."""

from __future__ import annotations

import time

import httpx
import pytest
from sqlalchemy import select

from hcsf.store.db import read_only
from hcsf.store.models import AuditLog
from hcsf.store.session_models import AnswerTap
from tests.waits import wait_until
from tests.web.conftest import TIMEOUT_S, log_in
from tests.web.test_browser import TABLET, browser  # noqa: F401  (the fixture)
from tests.web.test_tablet import PROTOCOL, _answers, _items, drive, registered, tablet_link

LABELS = PROTOCOL.questionnaire.scale.labels


@pytest.fixture
def link(server) -> str:
    """P001's tablet link for session 1."""
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as experimenter:
        log_in(experimenter)
        registered(experimenter, "P001")
        drive(server, "P001", 1)
        return tablet_link(experimenter, "P001", 1)


def _open(browser, server, link):  # noqa: F811
    context = browser.new_context(viewport=TABLET, has_touch=True, is_mobile=True)
    page = context.new_page()
    page.goto(server.url + link)
    return context, page


def _tap(page, item: str, rating: int) -> None:
    page.locator(f"#item-{item} .choice span").get_by_text(LABELS[rating - 1], exact=True).tap()


def _stored(server, item: str, rating: int, timeout_s: float = 20.0) -> dict[str, int]:
    """The stored answers once `item` holds `rating` (taps are saved in the background)."""
    deadline = time.monotonic() + timeout_s
    while True:
        stored = {i: r for _, i, r in _answers(server)}
        if stored.get(item) == rating or time.monotonic() > deadline:
            return stored
        time.sleep(0.05)


@pytest.mark.slow
def test_two_tablets_on_one_link_keep_the_last_tap_and_show_it(server, link, browser):  # noqa: F811
    items = _items(1)
    context_a, a = _open(browser, server, link)
    context_b, b = _open(browser, server, link)

    # A stale screen: B shows 2, A then stores 4; B taps the 2 it still shows: it is sent.
    _tap(b, items[0], 2)
    assert _stored(server, items[0], 2)[items[0]] == 2
    _tap(a, items[0], 4)
    assert _stored(server, items[0], 4)[items[0]] == 4
    _tap(b, items[0], 2)
    assert _stored(server, items[0], 2)[items[0]] == 2, "the tap on the answer shown was lost"

    # A tap on A is shown on B at once, without B doing anything.
    _tap(a, items[1], 5)
    b.wait_for_selector(
        f'#item-{items[1]} input[value="5"]:checked', state="attached", timeout=10_000
    )
    a.wait_for_selector(
        f'#item-{items[0]} input[value="2"]:checked', state="attached", timeout=10_000
    )

    # An older tap made offline never overwrites a newer one from the other tablet.
    context_b.set_offline(True)
    b.locator(f"#item-{items[-1]}").scroll_into_view_if_needed()
    _tap(b, items[-1], 1)  # made first, on B, offline
    b.wait_for_selector("#save-status.offline")
    warning = b.locator("#save-status").bounding_box()
    assert warning["y"] >= 0 and warning["y"] + warning["height"] <= 120, warning  # at the top
    assert "Not saved yet" in b.inner_text("#save-status")
    time.sleep(0.3)
    _tap(a, items[-1], 4)  # made later, on A, online
    assert _stored(server, items[-1], 4)[items[-1]] == 4
    context_b.set_offline(False)
    b.wait_for_selector(
        f'#item-{items[-1]} input[value="4"]:checked', state="attached", timeout=20_000
    )

    def older_tap_arrived() -> bool:
        with read_only(server.engine) as s:
            outcomes = s.execute(select(AnswerTap.item_id, AnswerTap.rating, AnswerTap.outcome))
            return (items[-1], 1, "older") in {tuple(o) for o in outcomes}

    wait_until(older_tap_arrived, 20, "tablet B's offline tap, taken as the older one")
    assert {i: r for _, i, r in _answers(server)}[items[-1]] == 4
    with read_only(server.engine) as s:
        joined = s.scalars(select(AuditLog).where(AuditLog.action == "tablet_joined")).all()
        assert len(joined) == 1  # the second tablet on the link, audited once

    # Finish on A: B shows the done screen too, and the link reads nothing any more.
    for k, item in enumerate(items):
        if item not in (items[0], items[1], items[-1]):
            _tap(a, item, 1 + k % 5)
    a.locator("#save-status", has_text="All answers saved").wait_for()
    a.click("button.submit")
    a.wait_for_selector(".done")
    b.wait_for_selector(".done", timeout=10_000)
    stored = {i: r for _, i, r in _answers(server)}
    assert (stored[items[0]], stored[items[1]], stored[items[-1]]) == (2, 5, 4)
    token = link.removeprefix("/t/")
    read = httpx.get(f"{server.url}/api/v1/tablet", headers={"Authorization": f"Bearer {token}"})
    assert read.json()["answers"] == {} and read.json()["finished"] is True
    context_a.close()
    context_b.close()

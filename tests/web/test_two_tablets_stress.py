"""The two-tablet stress script (tests/bench/bench_two_tablets.py), short and with a fixed
seed, against the real app under uvicorn: random taps on two browser contexts of one link,
a reload and an offline spell; every item ends on its last tap, no tap lost or doubled."""

from __future__ import annotations

import httpx
import pytest

from tests.bench.bench_two_tablets import compare, ok, stress
from tests.web.conftest import TIMEOUT_S, log_in
from tests.web.test_browser import browser  # noqa: F401  (the fixture)
from tests.web.test_tablet import _items, drive, registered, tablet_link

TAPS = 40
SEED = 26
"""A seed whose 40 taps include a reload, an offline spell and an older tap kept out."""


@pytest.mark.slow
def test_forty_random_taps_on_two_tablets_end_on_the_last_tap_of_each_item(
    server,
    browser,  # noqa: F811
):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as experimenter:
        log_in(experimenter)
        registered(experimenter, "P001")
        drive(server, "P001", 1)
        link = tablet_link(experimenter, "P001", 1)
    run = stress(browser, server.url + link, _items(1), TAPS, SEED)
    counts = compare(server.engine, run)
    assert run.reloads and run.offline_taps and counts["older_taps_kept_out"], counts
    assert ok(counts), counts
    assert (counts["taps"], counts["rows"], counts["devices"]) == (TAPS, TAPS, 2)

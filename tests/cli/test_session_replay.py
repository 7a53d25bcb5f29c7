"""`hcsf session replay RUN_ID --html FILE`: one self-contained file that opens from disk in a
real Chromium with the network cut off and shows the run's first frame, its plots and events;
an unknown run is one line and exit code 2, and no file is written."""

from __future__ import annotations

import pytest

from hcsf.protocol import load_protocol, packaged_protocol_dir
from hcsf.store import migrate
from hcsf.store.db import make_engine
from tests.web.replay_run import participant, record_run
from tests.web.test_board_browser import SCREEN
from tests.web.test_browser import browser  # noqa: F401 (the fixture)
from tests.web.test_replay_browser import until

PROTOCOL = load_protocol(packaged_protocol_dir())


@pytest.fixture
def recorded(tmp_path):
    """A study database with P001's sessions 1 (300 steps) and 2 (2000 steps, a failure)."""
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    engine = make_engine(url)
    migrate.upgrade(engine)
    participant(engine, PROTOCOL, "P001")
    runs = (record_run(engine, PROTOCOL, "P001", 1, 300),
            record_run(engine, PROTOCOL, "P001", 2, 2000, failure_at=1500))  # fmt: skip
    engine.dispose()
    return url, runs


@pytest.mark.slow  # a browser, and an 8 MB page
def test_the_file_opens_offline_and_shows_a_frame(recorded, tmp_path, run_cli, browser):  # noqa: F811
    url, (first, second) = recorded
    out = tmp_path / "replay.html"
    code, said, err = run_cli("--db", url, "session", "replay", second, "--html", out,
                              "--with", first)  # fmt: skip
    assert code == 0, err
    assert said.startswith(f"replay of run {second}, {first} written to {out}")
    text = out.read_text(encoding="utf-8")
    assert "<script src=" not in text and "<link " not in text  # nothing fetched
    context = browser.new_context(viewport=SCREEN, offline=True)
    asked: list[str] = []
    context.route("**/*", lambda route: _local_only(route, asked))
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(out.as_uri())
    until(page, "window.hcsfReplay && hcsfReplay.firstFrameMs !== null && hcsfReplay.plotsReady "
                "&& hcsfReplay.allLoaded", 60)  # fmt: skip
    assert page.locator("#replay-scene").get_attribute("data-tick") == "0"
    assert page.locator("#replay-events button[data-kind=out_of_track]").get_attribute(
        "data-step") == "1500"  # fmt: skip
    page.evaluate("window.hcsfReplay.seek(1500)")
    until(page, "window.hcsfReplay.cursorTick === 1500")
    assert float(page.locator("#replay-readout").get_attribute("data-margin")) < 0
    assert page.locator("#replay-with").get_attribute("data-run") == str(first)
    assert asked == []
    assert errors == []
    context.close()


def _local_only(route, asked: list[str]) -> None:
    """Let the file itself load; refuse (and note) anything else the page asks for."""
    url = route.request.url
    if url.startswith("file:"):
        route.continue_()
    else:
        asked.append(url)
        route.abort()


def test_an_unknown_run_is_one_line_and_no_file(recorded, tmp_path, run_cli):
    url, (_, second) = recorded
    out = tmp_path / "replay.html"
    code, _, err = run_cli("--db", url, "session", "replay", second + 10, "--html", out)
    assert code == 2
    assert f"no recorded run {second + 10} in study {PROTOCOL.study.id!r}" in err
    assert not out.exists()

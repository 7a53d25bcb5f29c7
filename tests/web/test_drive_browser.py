"""A person drives in a real headless Chromium (Debian's, through Playwright): the drive view
over a real uvicorn server, the live host and a real SQLite file.

The study's protocol here is the packaged one with LRSF made to intervene at every tick and
the assigned condition in session 1 (tests/web/live_rig.py), so that each test drives one
short session of a participant of the group it needs.
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

import pytest

from hcsf.store.db import read_only
from hcsf.store.models import AuditLog
from hcsf.web.calibration import load_calibration
from hcsf.web.drive import link_of
from hcsf.web.live import LiveError, LiveOptions, frame_json
from tests.web.conftest import PASSWORD
from tests.web.live_rig import (
    Relay,
    intervening_protocol,
    recorded_steps,
    run_of,
    serve_rig,
    until,
)

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-background-networking",
         "--disable-component-update", "--no-first-run"]  # fmt: skip
ARTIFACTS = Path(__file__).resolve().parents[2] / "out" / "drive"
VIEW = {"width": 1280, "height": 720}
GROUPS = {"P001": "unassisted", "P002": "unassisted", "P003": "lrsf", "P004": "hcsf",
          "P005": "unassisted"}  # fmt: skip
WHEEL_ID = "Simulated Racing Wheel (Vendor: 046d Product: c24f)"
PAD = (
    'window.__pad = { id: "WHEEL_ID", index: 0, connected: true, mapping: "", buttons: [],'
    " axes: [0, 0, 1, 1], timestamp: 0 };"
    ' Object.defineProperty(navigator, "getGamepads", { value: () => [window.__pad] });'
).replace(
    "WHEEL_ID", WHEEL_ID
)  # a wheel on axis 0 (left lock -1), pedals on axes 2 and 3 (released +1, pressed -1)


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        folder = tmp_path_factory.mktemp("drive-browser")
        protocol = intervening_protocol(folder / "protocol")
        options = LiveOptions(minutes_scale=0.03, countdown_s=2.0, seed=11)  # session 1: 9 s
        yield from serve_rig(folder, GROUPS, protocol_dir=protocol, options=options, env=mp.setenv,
                             warm_up=True)  # fmt: skip


@pytest.fixture(autouse=True)
def no_session_left(rig, browser):
    """A test that fails mid-session leaves the rig free for the next one: its run aborted and
    its pages closed (a drive view left open would hold the rig's link, refusing the next)."""
    yield
    live = rig.host.running()
    if live is not None:
        rig.host.abort("tester", "test over")
        live.wait(30)
    for context in browser.contexts:
        context.close()
    until(lambda: not link_of(rig.app).connected, 10, "the closed drive view to leave the link")


@pytest.fixture(scope="module")
def browser():
    assert CHROMIUM.exists(), "Debian's chromium is needed at /usr/bin/chromium (make system-deps)"
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=str(CHROMIUM), args=FLAGS)
        yield chromium
        chromium.close()


def _logged_in_page(browser, base: str, pad: bool = False):
    context = browser.new_context(viewport=VIEW)
    if pad:
        context.add_init_script(PAD)
    page = context.new_page()
    page.goto(base + "/login")
    page.fill("input[name=username]", "alice")
    page.fill("input[name=password]", PASSWORD)
    page.click("button[type=submit]")
    page.wait_for_selector("text=Participants registered")
    return page


def _drive_view(browser, base: str, pad: bool = False, query: str = ""):
    page = _logged_in_page(browser, base, pad)
    page.goto(base + "/drive" + query)
    until(lambda: _js(page, "window.hcsfDrive.rendered > 2 && (window.hcsfDrive.status || window.hcsfDrive.refused)"), 120,
          "the drive view to render")  # fmt: skip
    return page


def _js(page, expression: str):
    """Evaluate in the page (a function, not a string: the page's CSP forbids eval)."""
    return page.evaluate(f"() => {{ try {{ return {expression}; }} catch (e) {{ return null; }} }}")


def _where(page, live) -> str:
    """Where the page and the session stand (for a timeout's message)."""
    page_says = _js(
        page, "[window.hcsfDrive.status, window.hcsfDrive.message, window.hcsfDrive.fps]"
    )
    return f"the page: {page_says}; the session: {live.status} {live.message!r}"


def _visible(page, selector: str) -> bool:
    return page.locator(selector).is_visible()


def _start(rig, code: str, driver: str = "person"):
    """Start session 1 of ``code`` and wait for its drive (a pause or an end fails at once)."""
    live = rig.host.start(code, 1, driver=driver, actor="alice")
    until(lambda: live.status not in ("countdown",), 180, f"session 1 of {code} to run")
    assert live.status == "running", f"session 1 of {code}: {live.status} {live.message!r}"
    return live


def _driving(live, steer_sign: int, faster_than: float = 0.0) -> bool:
    """The car's steering, in the loop's newest frame, is to that side, above that speed."""
    frame = live.publisher.latest()
    if frame is None:
        return False
    steer = frame.telemetry["controls"][0]
    return steer * steer_sign > 0 and (frame_json(frame)["speed"] or 0.0) > faster_than


def _end(rig, live) -> None:
    """Abort the session if it is still driving (on a slow machine it may have ended on its own:
    what it drove is recorded all the same), and wait for its run to close."""
    with contextlib.suppress(LiveError):  # it may end between the look and the abort
        rig.host.abort("alice", "test over")
    assert live.wait(30) and live.result is not None


def _hold(page, keys: list[str], seconds: float, sample=None) -> list:
    """Hold ``keys`` for ``seconds``, sampling the page every 50 ms with ``sample``."""
    for k in keys:
        page.keyboard.down(k)
    seen, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        if sample is not None:
            seen.append(sample(page))
        time.sleep(0.05)
    for k in keys:
        page.keyboard.up(k)
    return seen


CUES = """({
  step: window.hcsfDrive.cueStep, cue: window.hcsfDrive.cue, unit: window.hcsfDrive.cueUnit,
  status: window.hcsfDrive.status,
  steer: document.getElementById("cue-steer").hidden ? null : {
    dir: document.getElementById("cue-steer").dataset.direction,
    box: document.getElementById("cue-steer").getBoundingClientRect().toJSON() },
  pedal: document.getElementById("cue-pedal").hidden ? null : {
    dir: document.getElementById("cue-pedal").dataset.direction,
    box: document.getElementById("cue-pedal").getBoundingClientRect().toJSON() },
})"""


def _cues(page) -> dict:
    return _js(page, CUES)


def test_keyboard_input_moves_the_car_through_the_sessions_screens(rig, browser):
    page = _drive_view(browser, rig.url)
    assert _js(page, "window.hcsfDrive.renderer") == "worker"  # the scene off the main thread
    assert "The experimenter will start your session" in page.inner_text("#screen-waiting")
    live = rig.host.start("P001", 1, driver="person", actor="alice")
    until(lambda: _visible(page, "#screen-briefing"), 180, "the briefing")
    assert page.inner_text("#briefing-text") == live.briefing and live.briefing
    until(lambda: live.status == "running", 120, "the session to run")
    until(lambda: not _visible(page, "#screen-briefing") and _visible(page, "#hud"), 20,
          lambda: f"the HUD; {_where(page, live)}")  # fmt: skip

    # a pause from the dashboard's host reaches the view at once
    t0 = time.monotonic()
    rig.host.pause("alice")
    until(lambda: _visible(page, "#screen-paused"), 3, "the paused screen")
    assert time.monotonic() - t0 < 2.0  # a poll of 5 ms; the rest is the page's own pace
    # meanwhile a second drive view on the same session is refused, saying why
    second = _drive_view(browser, rig.url)
    until(lambda: _visible(second, "#screen-refused"), 10, "the second view's refusal")
    assert "another drive view is already connected" in second.inner_text("#refused-text")
    second.context.close()
    rig.host.resume("alice")
    until(lambda: not _visible(page, "#screen-paused"), 5,
          lambda: f"the view to drive on; {_where(page, live)}")  # fmt: skip

    samples = _hold(page, ["ArrowUp"], 2.0, _cues)
    samples += _hold(page, ["ArrowUp", "ArrowLeft"], 1.0, _cues)
    assert float(page.inner_text("#hud-speed")) > 10  # km/h
    assert all(s["steer"] is None and s["pedal"] is None for s in samples)  # unassisted
    until(lambda: live.status == "finished", 60, "the session's end")
    until(lambda: _visible(page, "#screen-finished"), 2, "the finish screen")
    assert "go to the tablet" in page.inner_text("#screen-finished")

    steps = recorded_steps(rig.engine, live.result.run_id)
    assert len(steps) == live.result.steps == 270
    assert not any(s.intervened for s in steps)
    assert max(s.human_throttle for s in steps) > 0.5  # the key pressed the throttle
    assert max(s.human_steer for s in steps) > 0  # ArrowLeft steered left (+)
    assert max(s.speed for s in steps) > 5  # m/s: the car moved
    moved = ((steps[-1].x - steps[0].x) ** 2 + (steps[-1].y - steps[0].y) ** 2) ** 0.5
    assert moved > 10
    page.context.close()


def test_the_scene_can_be_drawn_on_the_page_itself(rig, browser):
    # the fallback of a browser without OffscreenCanvas, forced: the same page, drawn in frame()
    page = _drive_view(browser, rig.url, query="?renderer=page")
    assert _js(page, "window.hcsfDrive.renderer") == "page"
    drawn = _js(page, "window.hcsfDrive.rendered")
    until(lambda: _js(page, "window.hcsfDrive.rendered") > drawn + 10, 30, "frames on the page")
    assert _js(page, "window.hcsfDrive.fps") > 0
    page.context.close()


def test_a_gamepad_steers_the_car_after_calibration(rig, browser):
    page = _logged_in_page(browser, rig.url, pad=True)
    page.goto(rig.url + "/drive/calibrate")
    page.wait_for_selector("#next")
    for axes in ([0, 0.1, 1, 1], [-1, 0.1, 1, 1], [1, 0.1, 1, 1], [0, 0.1, -1, 1], [0, 0, 1, -1]):
        page.evaluate("(a) => { window.__pad.axes = a; window.__pad.timestamp = performance.now(); }",
                      axes)  # fmt: skip
        page.click("#next")
    until(lambda: "Saved" in page.inner_text("#result"), 10, "the calibration to be saved")
    assert "throttle on axis 2 (inverted)" in page.inner_text("#result")
    stored = load_calibration(rig.data_dir)
    assert stored.calibration.device == WHEEL_ID and stored.calibration.steer.axis == 0
    assert (stored.calibration.throttle.axis, stored.calibration.brake.axis) == (2, 3)
    page.screenshot(path=str(_artifact("calibration.png")), full_page=True)

    page.goto(rig.url + "/drive")
    until(lambda: _js(page, "window.hcsfDrive.rendered > 2"), 120, "the drive view")
    live = _start(rig, "P002")
    set_axes = "(a) => { window.__pad.axes = a; window.__pad.timestamp = performance.now(); }"
    page.evaluate(set_axes, [-0.6, 0, -1, 1])  # wheel 60 % to the left, full throttle
    until(lambda: _js(page, "window.hcsfDrive.source") == "wheel", 5, "the wheel to be used")
    until(lambda: _js(page, "window.hcsfDrive.input")[0] > 0, 5, "the wheel's steer read")
    u = _js(page, "window.hcsfDrive.input")
    assert u[0] == pytest.approx((0.6 - 0.02) / 0.98, abs=1e-6)  # dead zone 0.02 taken out
    assert u[1:] == [1, -1]
    until(lambda: _driving(live, steer_sign=1, faster_than=3.0), 30, "the car to pick up speed")
    page.evaluate(set_axes, [0.5, 0, 1, -1])  # to the right, braking
    until(lambda: _driving(live, steer_sign=-1), 30, "the loop to steer right")
    _end(rig, live)
    steps = recorded_steps(rig.engine, live.result.run_id)
    assert max(s.human_steer for s in steps) > 0 and min(s.human_steer for s in steps) < 0
    assert max(s.human_throttle for s in steps) > 0 and max(s.human_brake for s in steps) > 0
    assert max(s.speed for s in steps) > 3
    page.context.close()


def _artifact(name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS / name


def _check_cues(samples: list[dict], steps_by_k: dict, centre: tuple[float, float]) -> int:
    """Every arrow sampled while the session ran (the page draws none on its other screens)
    matches its tick's recorded modification; returns how many had cues."""
    with_cue = 0
    for s in samples:
        step = steps_by_k.get(s["step"])
        if step is None or s["status"] != "running":
            continue
        d_steer = step.steer - step.human_steer
        d_long = ((step.throttle - step.human_throttle) - (step.brake - step.human_brake)) / 2
        if s["cue"] is None:
            assert s["steer"] is None and s["pedal"] is None
            assert not step.intervened
            continue
        with_cue += 1
        assert step.intervened
        assert s["cue"] == pytest.approx([d_steer, d_long], abs=2e-4)
        unit = s["unit"]
        for arrow, value, ends in ((s["steer"], d_steer, "lr"), (s["pedal"], d_long, "ud")):
            if abs(value) * unit < 1:
                assert arrow is None  # under a pixel: not drawn
                continue
            box = arrow["box"]
            if ends == "lr":
                assert arrow["dir"] == ("left" if value > 0 else "right")  # + = further left
                assert box["width"] == pytest.approx(abs(value) * unit, abs=1.0)
                edge = box["right"] if value > 0 else box["left"]
                assert edge == pytest.approx(centre[0], abs=1.0)  # drawn from the cue origin
            else:
                assert arrow["dir"] == ("up" if value > 0 else "down")  # + = more throttle
                assert box["height"] == pytest.approx(abs(value) * unit, abs=1.0)
                edge = box["bottom"] if value > 0 else box["top"]
                assert edge == pytest.approx(centre[1], abs=1.0)
    return with_cue


def test_the_cues_show_the_filters_modification_only_while_it_intervenes(rig, browser):
    page = _drive_view(browser, rig.url)
    centre = (VIEW["width"] / 2, VIEW["height"] * 0.6)

    live = _start(rig, "P003")  # LRSF made to intervene at every tick
    samples = _hold(page, ["ArrowUp", "ArrowRight"], 1.5, _cues)
    shot = None
    for _ in range(40):
        s = _cues(page)
        if s["steer"] and s["pedal"]:
            page.screenshot(path=str(shot := _artifact("cues.png")))
            break
        time.sleep(0.05)
    assert shot is not None, "no frame showed both arrows"
    samples += _hold(page, ["ArrowDown"], 1.0, _cues)
    _end(rig, live)
    steps = {s.step: s for s in recorded_steps(rig.engine, live.result.run_id)}
    assert all(s.intervened for s in steps.values())
    running = [s for s in samples if s["status"] == "running"]
    assert _check_cues(samples, steps, centre) >= 0.8 * len(running) and running
    # no word on the page names a filter or the group
    text = page.inner_text("body").lower()
    assert not any(w in text for w in ("hcsf", "lrsf", "filter", "group", "condition"))

    live = _start(rig, "P004")  # HCSF: intervenes only where the driver's input is unsafe
    samples = _hold(page, ["ArrowUp"], 2.0, _cues)
    _end(rig, live)
    steps = {s.step: s for s in recorded_steps(rig.engine, live.result.run_id)}
    _check_cues(samples, steps, centre)
    quiet = [s for s in samples if s["step"] in steps and not steps[s["step"]].intervened]
    assert quiet and all(s["steer"] is None and s["pedal"] is None for s in quiet)
    page.context.close()


def test_a_dropped_websocket_pauses_the_session_keeping_its_data(rig, browser):
    relay = Relay(rig.port)
    try:
        page = _drive_view(browser, relay.url)
        live = _start(rig, "P005")
        _hold(page, ["ArrowUp"], 1.5)
        relay.fall_silent()  # the network drops: neither end is told
        t0, dropped_at = time.monotonic(), time.time() * 1000
        until(lambda: live.status == "paused", 5, "the server to pause the session")
        server_s = time.monotonic() - t0
        # the page's end: when its link worker's watchdog called the link lost (epoch ms)
        lost = f"window.hcsfDrive.linkLostAt > {dropped_at} && window.hcsfDrive.linkLostAt"
        page_s = (
            until(lambda: _js(page, lost), 5, "the page to see the lost link") - dropped_at
        ) / 1000
        assert server_s < 2.5 and page_s < 2.5
        assert (
            "drive view lost its connection" in live.message
            and "data so far is kept" in live.message
        )
        # the page reconnects (new connections are carried) and shows the pause
        until(lambda: _visible(page, "#screen-paused"), 10, "the page to show the pause")
        assert "lost its connection" in page.inner_text("#paused-text")
        driven = live.publisher.latest().step + 1
        run_id = _run_id(rig, live)
        assert run_of(rig.engine, run_id).status == "running"  # paused, not ended
        # every tick driven before the drop is stored while the session waits
        until(lambda: len(recorded_steps(rig.engine, run_id)) == driven, 5, "the steps stored")
        kept = recorded_steps(rig.engine, run_id)
        assert driven > 30 and [k.step for k in kept] == list(range(driven))
        rig.host.abort("alice", "test over")
        assert live.wait(30) and live.result.steps == len(kept)
        with read_only(rig.engine) as s:
            lost = s.query(AuditLog).filter(AuditLog.action == "drive_view_lost").one()
        assert "nothing received" in lost.detail["reason"]
        page.context.close()
    finally:
        relay.close()


def _run_id(rig, live) -> int:
    from sqlalchemy import select

    from hcsf.store.models import Participant
    from hcsf.store.session_models import SessionRun

    with read_only(rig.engine) as s:
        return s.scalar(
            select(SessionRun.id)
            .join(Participant, Participant.id == SessionRun.participant_id)
            .where(Participant.code == live.code, SessionRun.session == live.number)
        )

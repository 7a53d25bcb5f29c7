"""Benchmark: the drive view in headless Chromium while a person's session runs.

Run with `make bench BENCH=drive` (under a minute). A real uvicorn server on loopback over a
fresh SQLite file, the live host (hcsf.web.live) driving session 1 of a participant on the
wall clock at 30 Hz, and Debian's Chromium (Playwright, headless, 1280x720) showing
``/drive`` and driven by key presses for ``BENCH_DRIVE_SECONDS`` (30) seconds, twice: with
the 3D scene drawn in its worker (the drive view's default where the browser has
OffscreenCanvas) and, as the baseline in the same run, on the page's main thread
(``/drive?renderer=page``, the fallback). Reports, for each:

- **frames per second** of the drive view's 3D scene (frames drawn over the window, and the
  p50 / p99 frame time), goal >= 30, and the page's own animation frames (HUD, cues, input);
- **input-to-applied latency**: from each key press (the browser's event time) to the tick
  that applied it (the loop's read of the LiveInput that first returns the new throttle),
  p50 / p99 / max, goal p99 <= 50 ms;
- **tick lateness** of the live loop with the view connected (p50 / p99 / max, late ticks),
  goal p99 <= 5 ms;
- the baseline in the same run: tick lateness of the same loop for the same time with no
  drive view connected (a synthetic driver).

The browser and its Playwright client run in a process of their own (as on the lab PC: the
server's process holds only the server and the loop). Where the OS grants it, the loop and
the server's event-loop thread run real-time (hcsf.study.runtime), as in `hcsf serve`.

Both clocks are the system's wall clock (the page's ``performance.timeOrigin + event.timeStamp``
and Python's ``time.time()``), on one machine. Prints and writes out/bench/drive.json.
"""

from __future__ import annotations

import json
import os
import platform
import random
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT))  # the tests' served rig (tests/web/live_rig.py)

import hcsf.study.clock as clock_module  # noqa: E402
from hcsf.web.live import LiveOptions  # noqa: E402
from tests.web.conftest import PASSWORD  # noqa: E402
from tests.web.live_rig import serve_rig, until  # noqa: E402

SECONDS = float(os.environ.get("BENCH_DRIVE_SECONDS", "30"))
CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-background-networking",
         "--disable-component-update", "--no-first-run"]  # fmt: skip


class _Env:
    def __init__(self) -> None:
        self.saved: dict[str, str | None] = {}

    def setenv(self, key: str, value: str) -> None:
        self.saved.setdefault(key, os.environ.get(key))
        os.environ[key] = value


def capture_clocks() -> list:
    """Every WallClock the live host makes from now on (to read its lateness afterwards)."""
    made: list = []
    original = clock_module.WallClock

    class Captured(original):  # type: ignore[misc, valid-type]
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            made.append(self)

    clock_module.WallClock = Captured
    return made


def percentiles(values_ms: list[float] | np.ndarray) -> dict[str, float]:
    v = np.asarray(values_ms, dtype=float)
    if v.size == 0:
        return {"n": 0}
    return {"n": int(v.size), "p50": round(float(np.percentile(v, 50)), 2),
            "p99": round(float(np.percentile(v, 99)), 2), "max": round(float(v.max()), 2)}  # fmt: skip


def lateness(clock) -> dict[str, float]:
    stats = percentiles(clock.lateness * 1000)
    stats["late_ticks"] = int(clock.late_ticks)
    return stats


def main() -> int:
    clocks = capture_clocks()
    env = _Env()
    scale = (SECONDS + 12) / 300  # session 1 (5 min) lasts the window and the page's start
    options = LiveOptions(minutes_scale=scale, countdown_s=1.0, seed=21)
    with tempfile.TemporaryDirectory() as tmp:
        groups = {"P001": "hcsf", "P002": "hcsf", "P003": "hcsf"}
        rig_iter = serve_rig(Path(tmp), groups, options=options, env=env.setenv, warm_up=True)
        rig = next(rig_iter)
        try:
            base = baseline(rig)
            base_clock = clocks[-1]
            on_page = with_view(rig, clocks, base_clock, "P003", "?renderer=page")
            result = with_view(rig, clocks, base_clock, "P001", "")
        finally:
            rig_iter.close()
    result["baseline_no_view"] = base
    result["baseline_scene_on_the_page"] = on_page
    report(result)
    return 0


def baseline(rig) -> dict:
    """The same loop, a synthetic driver, no drive view: its tick lateness over the window."""
    live = rig.host.start("P002", 1, driver="synthetic", actor="bench")
    running(live, "the baseline session")
    print("baseline running", file=sys.stderr)
    time.sleep(SECONDS)
    rig.host.abort("bench", "baseline over")
    live.wait(30)
    return {"ticks": live.result.steps}


def with_view(rig, clocks, baseline_clock, code: str, query: str) -> dict:
    """Session 1 of ``code`` driven from ``/drive{query}`` by key presses over the window.

    The browser and its Playwright client run in a process of their own (``browse``), as on
    the lab PC, where the browser is not inside the server: this process holds only the
    server and the loop whose lateness is measured."""
    cmd = [sys.executable, __file__, "--browse", rig.url + "/drive" + query]
    child = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        renderer = _expect(child, "ready")["renderer"]
        live = rig.host.start(code, 1, driver="person", actor="bench")
        running(live, "the session with the drive view")
        view_clock = clocks[-1]
        applied = instrument(live)
        child.stdin.write("go\n")
        child.stdin.flush()
        page = _expect(child, "done")
        rig.host.abort("bench", "bench over")
        live.wait(30)
    finally:
        child.stdin.close()
        child.wait(60)
    latencies = match(page["presses"], applied)
    return {
        "command": "make bench BENCH=drive",
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.platform()}",
        "load_1min": round(os.getloadavg()[0], 2),
        "window_s": page["window_s"],
        "page_status": page["status"],
        "renderer": renderer,
        "fps": page["fps"],
        "page_fps": page["page_fps"],
        "frame_ms": percentiles(page["frame_ms"]),
        "key_events": len(page["presses"]),
        "applied_events": len(latencies),
        "input_to_applied_ms": percentiles(latencies),
        "tick_lateness_ms_with_view": lateness(view_clock),
        "tick_lateness_ms_baseline": lateness(baseline_clock),
        "ticks": live.result.steps,
    }


def _expect(child: subprocess.Popen, kind: str) -> dict:
    """The browser process's next message, which must be ``kind``."""
    line = child.stdout.readline()
    if not line:
        raise SystemExit(f"the browser process ended before saying {kind!r}")
    message = json.loads(line)
    if message.get("kind") != kind:
        raise SystemExit(f"the browser process said {message!r}, not {kind!r}")
    return message


def browse(url: str) -> int:
    """The browser's side (its own process): log in, open the drive view, say ``ready``; on
    ``go`` press the keys over the window and say ``done`` with what the page measured."""
    from playwright.sync_api import sync_playwright

    def say(kind: str, **fields) -> None:
        print(json.dumps({"kind": kind, **fields}), flush=True)

    base = url.split("/drive")[0]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        page = browser.new_page(viewport={"width": 1280, "height": 720})
        page.goto(base + "/login")
        page.fill("input[name=username]", "alice")
        page.fill("input[name=password]", PASSWORD)
        page.click("button[type=submit]")
        page.wait_for_selector("text=Participants registered")
        page.goto(url)
        js = lambda e: page.evaluate(f"() => {e}")  # noqa: E731
        until(lambda: js("Boolean(window.hcsfDrive && window.hcsfDrive.rendered > 2)"), 120)
        say("ready", renderer=js("window.hcsfDrive.renderer"))
        if sys.stdin.readline().strip() != "go":
            return 1
        until(lambda: js("window.hcsfDrive.status") == "running", 30, "the page to run")
        rendered0, t0 = js("window.hcsfDrive.rendered"), time.monotonic()
        page_frames0 = js("window.hcsfDrive.pageFrames")
        presses: list[tuple[float, int]] = []
        rng = random.Random(5)
        while time.monotonic() - t0 < SECONDS:
            page.keyboard.down("ArrowUp")
            time.sleep(rng.uniform(0.02, 0.05))
            presses.append((js("window.hcsfDrive.keyboard.changedAt"), 1))
            time.sleep(rng.uniform(0.15, 0.35))
            page.keyboard.up("ArrowUp")
            time.sleep(rng.uniform(0.02, 0.05))
            presses.append((js("window.hcsfDrive.keyboard.changedAt"), -1))
            time.sleep(rng.uniform(0.15, 0.35))
        elapsed = time.monotonic() - t0
        rendered = js("window.hcsfDrive.rendered") - rendered0
        page_frames = js("window.hcsfDrive.pageFrames") - page_frames0
        frame_ms = js(
            "window.hcsfDrive.frameMs.slice(-Math.min(window.hcsfDrive.frameMs.length, 1200))"
        )
        say("done", presses=presses, window_s=round(elapsed, 1), status=js("window.hcsfDrive.status"),
            fps=round(rendered / elapsed, 1), page_fps=round(page_frames / elapsed, 1),
            frame_ms=frame_ms)  # fmt: skip
        browser.close()
    return 0


def running(live, what: str) -> None:
    """Wait for the session's drive; a pause or an end in its countdown stops the bench, saying
    why (no figures from a session that did not run)."""
    until(lambda: live.status != "countdown", 180, what)
    if live.status != "running":
        raise SystemExit(f"{what} did not run: {live.status} {live.message!r}")


def instrument(live) -> list[tuple[float, float]]:
    """Record (wall time ms, throttle) at every tick's read of the live input."""
    source, applied = live.input, []
    read = source.read

    def timed_read():
        u = read()
        applied.append((time.time() * 1000, float(u[1])))
        return u

    source.read = timed_read  # the loop calls source.read() at each tick
    return applied


def match(presses: list[tuple[float, int]], applied: list[tuple[float, float]]) -> list[float]:
    """Each key event's latency: to the first tick after it that applied its throttle."""
    out = []
    for when, sign in presses:
        hit = next((t for t, thr in applied if t >= when and np.sign(thr) == sign), None)
        if hit is not None and hit - when < 1000:
            out.append(hit - when)
    return out


def report(result: dict) -> None:
    out = REPO_ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    (out / "drive.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--browse":
        sys.exit(browse(sys.argv[2]))
    sys.exit(main())

"""Benchmark: the live dashboard's telemetry while a session runs at 30 Hz, and what watching
costs the loop.

Run with `make bench BENCH=live`. The server is a process of its own (the app of `hcsf serve`
under uvicorn, over a fresh SQLite file), as on the lab PC; this script is the experimenter's
side. Three sessions of ``BENCH_LIVE_SECONDS`` (12) seconds each, session 1 with a synthetic
driver of skill 3, started from the dashboard (login, the Start form):

1. **not watched**: nobody opens the live stream;
2. **watched by a WebSocket client** (this process, standing for the browser): updates per
   second (messages holding frames), frames lost, and the lag from the loop's publishing of a
   frame to its arrival here (both clocks are this machine's ``time.time``);
3. **watched by the live page in headless Chromium** (skipped without /usr/bin/chromium, or
   with ``BENCH_LIVE_BROWSER=0``): the same figures as the page's own script counts them
   (``window.hcsfLive``), after JSON parsing, at the browser end.

For each, the server reports the loop's tick lateness (p50 / p99 / max, late ticks). Goals
(issue 14): ≥ 10 updates/s, lag ≤ 200 ms, lateness no worse while watched.
Prints and writes out/bench/live.json.
"""

from __future__ import annotations

import json
import os
import platform
import socket
import subprocess
import sys
import tempfile
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

import httpx
import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[2]
SECONDS = float(os.environ.get("BENCH_LIVE_SECONDS", "12"))
BROWSER = os.environ.get("BENCH_LIVE_BROWSER", "1") != "0" and Path("/usr/bin/chromium").exists()
PASSWORD = "bench password 1"
_ENDED = ("finished", "aborted", "failed")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--no-first-run"]  # fmt: skip


# --- the server process ---------------------------------------------------------------------


def serve(db_url: str, port: int, stats_path: str) -> None:
    """The server side (run as `bench_live.py serve ...`): the app under uvicorn; writes each
    ended session's tick lateness to ``stats_path``."""
    import uvicorn

    from hcsf.context import settings_from
    from hcsf.protocol import packaged_protocol_dir
    from hcsf.web.app import create_app
    from hcsf.web.live import LiveOptions

    scale = SECONDS / 300.0  # session 1 lasts 5 minutes
    options = LiveOptions(minutes_scale=scale, countdown_s=0.0, seed=7, warm_up=True)
    settings = settings_from(database_url=db_url, protocol_dir=packaged_protocol_dir())
    app = create_app(settings, None, options)

    def record() -> None:
        done: dict[str, dict] = {}
        while True:
            live = app.state.live.current()
            if live is not None and not live.active and live.code not in done:
                late = live.clock.lateness * 1000 if live.clock is not None else np.zeros(1)
                done[live.code] = {
                    "status": live.status, "ticks": int(late.size),
                    "late_p50_ms": float(np.percentile(late, 50)),
                    "late_p99_ms": float(np.percentile(late, 99)),
                    "late_max_ms": float(late.max()),
                    "late_ticks": live.result.late_ticks if live.result else None,
                    "steps": live.result.steps if live.result else None,
                }  # fmt: skip
                Path(stats_path).write_text(json.dumps(done))
            time.sleep(0.1)

    threading.Thread(target=record, daemon=True).start()
    uvicorn.run(app, host="127.0.0.1", port=port, log_level="warning")


# --- the experimenter's side -----------------------------------------------------------------


def prepare(db_url: str) -> None:
    """A migrated study with the bench's login and three participants (HCSF, LRSF, HCSF)."""
    from hcsf.protocol import load_protocol, packaged_protocol_dir
    from hcsf.store import migrate
    from hcsf.store.accounts import add_experimenter
    from hcsf.store.db import make_engine, transaction
    from hcsf.store.participants import add_participant
    from hcsf.store.studies import ensure_study
    from hcsf.study.assignment import override

    engine = make_engine(db_url)
    migrate.upgrade(engine)
    protocol = load_protocol(packaged_protocol_dir())
    with transaction(engine) as s:
        add_experimenter(s, "bench", PASSWORD, "bench", "Bench")
        study = ensure_study(s, protocol, "bench")
        for code, arm in (("P001", "hcsf"), ("P002", "lrsf"), ("P003", "hcsf")):
            add_participant(s, study.id, code, 3, "bench")
            override(s, protocol, study, code, arm, "benchmark", "bench")
    engine.dispose()


def logged_in(base: str) -> httpx.Client:
    import re

    client = httpx.Client(base_url=base, timeout=120)
    page = client.get("/login").text
    token = re.search(r'name="form_token" value="([^"]*)"', page).group(1)
    client.post("/login", data={"username": "bench", "password": PASSWORD, "form_token": token})
    return client


def csrf(client: httpx.Client) -> str:
    import re

    return re.search(r'name="csrf" value="([^"]*)"', client.get("/live").text).group(1)


def start(client: httpx.Client, code: str) -> None:
    r = client.post(f"/participants/{code}/sessions/1/start",
                    data={"csrf": csrf(client), "driver": "synthetic", "skill": "3"})  # fmt: skip
    assert r.status_code == 303, r.text


def wait_ended(stats_path: Path, code: str, timeout: float = 300) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if stats_path.exists() and code in (done := json.loads(stats_path.read_text() or "{}")):
            return done[code]
        time.sleep(0.2)
    raise RuntimeError(f"session of {code} did not end")


def stream_figures(arrivals: list[float], lags: list[float], steps: list[int]) -> dict:
    """Updates/s over the running span, lag percentiles, frames lost (gaps in the steps)."""
    span = arrivals[-1] - arrivals[0] if len(arrivals) > 1 else float("nan")
    lag = np.asarray(lags) * 1000
    lost = (steps[-1] - steps[0] + 1 - len(set(steps))) if steps else None
    return {
        "updates": len(arrivals),
        "updates_per_s": (len(arrivals) - 1) / span if span > 0 else float("nan"),
        "lag_p50_ms": float(np.percentile(lag, 50)),
        "lag_p99_ms": float(np.percentile(lag, 99)),
        "lag_max_ms": float(lag.max()),
        "frames": len(steps),
        "frames_lost": lost,
    }


def watch_websocket(port: int, cookie: str) -> dict:
    """Read the stream while the session runs: every message with frames is one update."""
    from websockets.sync.client import connect

    arrivals, lags, steps = [], [], []
    with connect(f"ws://127.0.0.1:{port}/live/ws",
                 additional_headers={"Cookie": f"hcsf_login={cookie}"}) as ws:  # fmt: skip
        while True:
            message = json.loads(ws.recv(timeout=300))
            received = time.time()
            state = message["state"]
            if message["frames"]:
                arrivals.append(received)
                lags.extend(received - f["wall_time"] for f in message["frames"])
                steps.extend(f["step"] for f in message["frames"])
            if state and state["status"] in _ENDED:
                break
    return stream_figures(arrivals, lags, steps)


def watch_browser(base: str, code: str) -> dict:
    """The live page in headless Chromium: the page's own counts (after JSON parsing)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS)
        page = browser.new_page(viewport={"width": 1280, "height": 1000})
        page.set_default_timeout(300_000)
        page.goto(base + "/login")
        page.fill("input[name=username]", "bench")
        page.fill("input[name=password]", PASSWORD)
        page.click("button[type=submit]")
        page.goto(base + f"/participants/{code}")
        page.select_option("#start-session select[name=driver]", "synthetic")
        page.select_option("#start-session select[name=skill]", "3")
        page.click("#start-session button")
        page.wait_for_url("**/live")
        while page.evaluate("hcsfLive.state && hcsfLive.state.status") not in _ENDED:
            time.sleep(0.5)
        arrivals, lags = page.evaluate("[hcsfLive.arrivals, hcsfLive.lags]")
        frames, draws = page.evaluate("[hcsfLive.frames, hcsfLive.draws]")
        browser.close()
    figures = stream_figures(arrivals, lags, [])
    figures.update(frames=frames, frames_lost=None, chart_draws=draws)
    return figures


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> None:
    began = time.perf_counter()
    load_before = os.getloadavg()
    work = Path(tempfile.mkdtemp(prefix="hcsf-bench-live-"))
    db_url = f"sqlite:///{work / 'study.sqlite'}"
    prepare(db_url)
    port, stats = free_port(), work / "sessions.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(REPO_ROOT / "platform"), str(REPO_ROOT / "analysis"), os.environ.get("PYTHONPATH", "")])}  # fmt: skip
    server = subprocess.Popen([sys.executable, __file__, "serve", db_url, str(port), str(stats)],
                              env=env)  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                httpx.get(base + "/login", timeout=2)
                break
            except httpx.TransportError:
                if time.monotonic() > deadline or server.poll() is not None:
                    raise RuntimeError("the server did not start") from None
                time.sleep(0.2)
        client = logged_in(base)
        start(client, "P002")  # 1. nobody watches
        quiet = wait_ended(stats, "P002")
        start(client, "P001")  # 2. a WebSocket client watches
        ws = watch_websocket(port, client.cookies["hcsf_login"])
        watched = wait_ended(stats, "P001")
        browser = browser_loop = None
        if BROWSER:  # 3. the live page in Chromium watches
            browser = watch_browser(base, "P003")
            browser_loop = wait_ended(stats, "P003")
        client.close()
    finally:
        server.terminate()
        server.wait(30)
    result = {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.python_implementation()} "
        f"{platform.python_version()}",
        "load_average_before_after": [round(load_before[0], 2), round(os.getloadavg()[0], 2)],
        "session_seconds": SECONDS,
        "loop_not_watched": quiet,
        "loop_watched_websocket": watched,
        "stream_websocket_client": ws,
        "loop_watched_browser": browser_loop,
        "stream_browser": browser,
        "wall_s": round(time.perf_counter() - began, 1),
    }
    print(json.dumps(result, indent=2))
    out = REPO_ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    (out / "live.json").write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "serve":
        serve(sys.argv[2], int(sys.argv[3]), sys.argv[4])
    else:
        main()

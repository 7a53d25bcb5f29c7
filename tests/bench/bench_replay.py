"""Benchmark: the replay of an 18,000-step run (10 minutes at 30 Hz) in Chromium.

A real SQLite study with one recorded run of ``--steps`` ticks (written by the batch writer, a
failure at two thirds), served by the real app under uvicorn on loopback, opened by Debian's
Chromium under Playwright at 1400 × 900 after a real login. Each of ``--loads`` fresh page loads
measures the time to the first frame (navigation start to the scene drawn at tick 0: the page,
plotly.js, three.js, the run's header and its first window), to the plots drawn, and to every
window loaded; then scrubs to ``--scrubs`` random places, first while the rest is still loading
(each one a window not yet there: fetched, then drawn) and then with everything loaded: the time
from the scrub to the scene, the plots' cursor and the map all showing that tick; an unloaded
scrub is also split (the few seconds around the tick arrived, drawn, then painted: the total).
Each window request's server wait and whole time come from the page's resource timing, by its
number of steps. The page's memory is the JS heap (CDP Performance.getMetrics) once everything
is loaded.

Against another tree (the code before a change), in the same run:
``PYTHONPATH=/tmp/base/platform .venv/bin/python tests/bench/bench_replay.py`` (the served
code is the tree's; this script and the recorded run are this checkout's).

    .venv/bin/python tests/bench/bench_replay.py [--steps 18000] [--loads 3] [--scrubs 20]
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
FIRST_FRAME_GOAL_MS = 2000.0
SCRUB_GOAL_MS = 200.0
WINDOW = 900  # static/replay/replay.js


def build(url: str, steps: int) -> int:
    """The study, one account and the recorded run; its id."""
    from hcsf.protocol import load_protocol, packaged_protocol_dir
    from hcsf.store import migrate
    from hcsf.store.accounts import add_experimenter
    from hcsf.store.db import make_engine, transaction
    from tests.web.conftest import PASSWORD
    from tests.web.replay_run import participant, record_run

    protocol = load_protocol(packaged_protocol_dir())
    engine = make_engine(url)
    migrate.upgrade(engine)
    with transaction(engine) as s:
        add_experimenter(s, "alice", PASSWORD, "bench", "Alice A.")
    participant(engine, protocol, "P001")
    run_id = record_run(engine, protocol, "P001", 1, steps, failure_at=steps * 2 // 3)
    engine.dispose()
    return run_id


def _until(page, condition: str, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not page.evaluate(condition):
        assert time.monotonic() < deadline, f"not within {timeout_s} s: {condition}"
        time.sleep(0.02)


REQUESTS = """performance.getEntriesByType("resource").filter((e) => e.name.includes("/steps?"))
  .map((e) => { const q = new URL(e.name).searchParams;
    return { steps: q.get("to") - q.get("from"), wait: e.responseStart - e.requestStart,
             total: e.responseEnd - e.startTime }; })"""
"""Each window request of the page: its steps, the server's wait (request sent to the first byte
of the answer) and its whole time (queued, sent, answered, read)."""


def _by_size(requests: list[dict]) -> dict:
    """Median wait and whole time of the page's window requests, by their number of steps."""
    out = {}
    for size in sorted({r["steps"] for r in requests}):
        rs = [r for r in requests if r["steps"] == size]
        out[str(size)] = {"n": len(rs), "wait_ms": round(statistics.median(r["wait"] for r in rs), 1),
                          "total_ms": round(statistics.median(r["total"] for r in rs), 1)}  # fmt: skip
    return out


def one_load(context, base: str, run_id: int, steps: int, scrubs: int, rng) -> dict:
    """One fresh page: first frame, plots, all loaded; scrubs while loading and after; heap."""
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{base}/sessions/{run_id}/replay", wait_until="commit")
    _until(page, "window.hcsfReplay && hcsfReplay.firstFrameMs !== null")
    first = page.evaluate("hcsfReplay.firstFrameMs")
    marks = page.evaluate("hcsfReplay.marks")
    windows = -(-steps // WINDOW)
    cold, parts = [], []
    for w in rng.sample(range(1, windows), min(3, windows - 1)):  # not loaded yet, most likely
        if page.evaluate(f"hcsfReplay.main.loaded.has({w})"):
            continue
        tick = w * WINDOW + rng.randrange(WINDOW)
        cold.append(page.evaluate(f"hcsfReplay.seek({tick})"))
        parts.append(
            page.evaluate("[hcsfReplay.lastPartMs ?? null, hcsfReplay.lastDrawnMs ?? null]")
        )
    _until(page, "hcsfReplay.allLoaded && hcsfReplay.plotsReady && hcsfReplay.mapReady")
    loaded = page.evaluate("performance.now()")
    plots = page.evaluate("hcsfReplay.plotsReadyMs")
    time.sleep(0.5)
    warm = [page.evaluate(f"hcsfReplay.seek({rng.randrange(steps)})") for _ in range(scrubs)]
    requests = page.evaluate(REQUESTS)
    tracks = page.evaluate(
        'performance.getEntriesByType("resource").filter((e) => '
        'e.name.endsWith("/track.json")).length'
    )
    cdp = context.new_cdp_session(page)
    cdp.send("Performance.enable")
    metrics = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
    assert errors == [], errors
    page.close()
    return {"first_frame_ms": first, "marks": marks, "plots_ms": plots, "all_loaded_ms": loaded,
            "cold_scrub_ms": [c for c in cold if c is not None], "warm_scrub_ms": warm,
            "cold_part_ms": [p[0] for c, p in zip(cold, parts, strict=True) if c is not None and p[0]],
            "cold_drawn_ms": [p[1] for c, p in zip(cold, parts, strict=True) if c is not None and p[1]],
            "requests": requests, "tracks": tracks,
            "heap_mb": metrics["JSHeapUsedSize"] / 1e6}  # fmt: skip


def measure(url: str, run_id: int, steps: int, loads: int, scrubs: int) -> dict:
    from playwright.sync_api import sync_playwright

    from hcsf.context import settings_from
    from hcsf.protocol import packaged_protocol_dir
    from hcsf.web.app import create_app
    from tests.web.conftest import PASSWORD, uvicorn_thread
    from tests.web.test_browser import CHROMIUM, FLAGS

    rng = random.Random(30)
    app = create_app(settings_from(database_url=url, protocol_dir=packaged_protocol_dir()))
    with uvicorn_thread(app) as port, sync_playwright() as p:
        base = f"http://127.0.0.1:{port}"
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=FLAGS)
        context = browser.new_context(viewport={"width": 1400, "height": 900})
        login = context.new_page()
        login.goto(base + "/login")
        login.fill("input[name=username]", "alice")
        login.fill("input[name=password]", PASSWORD)
        login.click("button[type=submit]")
        login.wait_for_selector("text=Participants registered")
        login.close()
        one_load(context, base, run_id, steps, 2, rng)  # warm-up: the server's first requests
        runs = [one_load(context, base, run_id, steps, scrubs, rng) for _ in range(loads)]
        browser.close()
    cold = [ms for r in runs for ms in r["cold_scrub_ms"]]
    page_tracks = [r["tracks"] for r in runs]
    warm = [ms for r in runs for ms in r["warm_scrub_ms"]]
    parts = [ms for r in runs for ms in r["cold_part_ms"]]
    drawn = [ms for r in runs for ms in r["cold_drawn_ms"]]

    def p95(xs: list[float]) -> float:
        return sorted(xs)[max(0, round(0.95 * len(xs)) - 1)]

    return {
        "first_frame_ms": [round(r["first_frame_ms"]) for r in runs],
        "first_frame_stages_ms": [{k: round(v) for k, v in r["marks"].items()} for r in runs],
        "plots_drawn_ms": [round(r["plots_ms"]) for r in runs],
        "all_loaded_ms": [round(r["all_loaded_ms"]) for r in runs],
        "scrub_unloaded_ms": {"n": len(cold), "median": round(statistics.median(cold), 1),
                              "max": round(max(cold), 1)} if cold else None,
        "scrub_unloaded_part_arrived_ms": {"n": len(parts), "median": round(statistics.median(parts), 1),
                                           "max": round(max(parts), 1)} if parts else None,
        "scrub_unloaded_drawn_ms": {"n": len(drawn), "median": round(statistics.median(drawn), 1),
                                    "max": round(max(drawn), 1)} if drawn else None,
        "track_requests": page_tracks,
        "window_requests": _by_size([q for r in runs for q in r["requests"]]),
        "scrub_loaded_ms": {"n": len(warm), "median": round(statistics.median(warm), 1),
                            "p95": round(p95(warm), 1), "max": round(max(warm), 1)},
        "heap_mb": [round(r["heap_mb"], 1) for r in runs],
    }  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=18_000)
    parser.add_argument("--loads", type=int, default=3)
    parser.add_argument("--scrubs", type=int, default=20)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="hcsf-bench-replay-") as folder:
        url = f"sqlite:///{Path(folder) / 'study.sqlite'}"
        t = time.perf_counter()
        run_id = build(url, args.steps)
        built = time.perf_counter() - t
        result = measure(url, run_id, args.steps, args.loads, args.scrubs)
    result.update(steps=args.steps, build_s=round(built, 1))
    print(json.dumps(result, indent=2))
    first = max(result["first_frame_ms"])
    scrub = max(result["scrub_loaded_ms"]["p95"],
                (result["scrub_unloaded_ms"] or {"max": 0})["max"])  # fmt: skip
    ok = first <= FIRST_FRAME_GOAL_MS and scrub <= SCRUB_GOAL_MS
    print(f"first frame ≤ {first} ms (goal {FIRST_FRAME_GOAL_MS:.0f}); scrub ≤ {scrub} ms "
          f"(goal {SCRUB_GOAL_MS:.0f}): {'within' if ok else 'OVER'} the goals")  # fmt: skip
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

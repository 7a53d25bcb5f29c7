"""Benchmark: two tablets on one link, random taps, reloads and offline spells (issue 26).

Run with `make bench BENCH=two_tablets`. Two browser contexts of Debian's headless Chromium
(two tablets: their own storage, their own clocks) open one tablet link served by `hcsf
serve` on loopback, over a migrated SQLite file. A seeded random script makes 200 taps, each
on a random tablet, item and rating: now and then a tablet reloads its page, or goes offline
(`context.set_offline`) for a few of its taps and comes back. When both have sent everything
the database is compared with the script: every item's stored answer must be its last tap by
time, and every tap must be in `answer_tap` once (0 lost, 0 duplicated), under its tablet's
device, in the order it was made. Also measured: how far each tap's server-clock instant is
from when the script tapped. Writes out/bench/two_tablets.json; exit 1 on any mismatch.
`tests/web/test_two_tablets_stress.py` runs a short fixed-seed version in the test suite.
"""

from __future__ import annotations

import itertools
import json
import os
import platform
import random
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from sqlalchemy import Engine, select

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))  # the tests' helpers: tests.bench.bench_tablets

from hcsf.protocol import load_protocol, packaged_protocol_dir  # noqa: E402
from hcsf.store.accounts import aware  # noqa: E402
from hcsf.store.db import read_only  # noqa: E402
from hcsf.store.session_models import AnswerTap, QuestionnaireResponse  # noqa: E402

TAPS = 200
SEED = 26
P_RELOAD = 0.04
"""Per tap, on an online tablet: reload the page first (a participant's stray swipe)."""
P_OFFLINE = 0.06
SPELL_TAPS = (2, 8)
"""Per tap, on an online tablet: go offline first, for this many of its own taps."""
GAP_S = (0.02, 0.12)
"""Between two taps of the script (real participants on two tablets are seconds apart)."""
SAME_ITEM_GAP_S = 0.1
"""At least this between taps on one item on the two tablets: the order of taps closer than
a request's trip to the server (the instant's error) is not defined (docs/web.md)."""
CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--no-first-run"]  # fmt: skip
TABLET = {"width": 820, "height": 1180}
OUT = REPO / "out" / "bench"


@dataclass
class ScriptTap:
    """One tap of the script: which tablet, item and rating, and when (wall clock, s)."""

    tablet: int
    item: str
    rating: int
    before: float
    after: float


@dataclass
class Stress:
    """What the script did, for the comparison."""

    taps: list[ScriptTap] = field(default_factory=list)
    reloads: int = 0
    offline_spells: int = 0
    offline_taps: int = 0
    devices: list[str] = field(default_factory=list)
    wall_s: float = 0.0


def _tap(page, item: str, rating: int, labels: tuple[str, ...]) -> None:
    page.locator(f"#item-{item} .choice span").get_by_text(labels[rating - 1], exact=True).tap()


def _settled(page, timeout_s: float) -> None:
    """Wait until the tablet has no tap left to send."""
    deadline = time.monotonic() + timeout_s
    while page.locator("fieldset.item.pending").count() or page.locator(".offline").count():
        if time.monotonic() > deadline:
            raise AssertionError(f"a tablet still has unsent taps after {timeout_s:.0f} s")
        time.sleep(0.1)


def stress(browser, url: str, items: list[str], taps: int, seed: int) -> Stress:
    """Run the random script on two contexts of `browser` at tablet link `url`."""
    labels = load_protocol(packaged_protocol_dir()).questionnaire.scale.labels
    rng = random.Random(seed)
    result = Stress()
    contexts = [browser.new_context(viewport=TABLET, has_touch=True, is_mobile=True)
                for _ in range(2)]  # fmt: skip
    pages = [c.new_page() for c in contexts]
    for page in pages:
        page.goto(url)
    offline_left = [0, 0]
    start = time.monotonic()
    for _ in range(taps):
        t = rng.randrange(2)
        page = pages[t]
        if not offline_left[t] and rng.random() < P_RELOAD:
            page.reload()
            result.reloads += 1
        if not offline_left[t] and rng.random() < P_OFFLINE:
            contexts[t].set_offline(True)
            offline_left[t] = rng.randint(*SPELL_TAPS)
            result.offline_spells += 1
        item, rating = rng.choice(items), rng.randint(1, 5)
        page.locator(f"#item-{item}").scroll_into_view_if_needed()
        previous = result.taps[-1] if result.taps else None
        if previous and (previous.item, previous.tablet) == (item, 1 - t):
            time.sleep(max(0.0, SAME_ITEM_GAP_S - (time.time() - previous.after)))
        before = time.time()
        _tap(page, item, rating, labels)
        result.taps.append(ScriptTap(t, item, rating, before, time.time()))
        if offline_left[t]:
            result.offline_taps += 1
            offline_left[t] -= 1
            if not offline_left[t]:
                contexts[t].set_offline(False)
        time.sleep(rng.uniform(*GAP_S))
    for context in contexts:
        context.set_offline(False)
    for page in pages:
        _settled(page, 60)
    result.wall_s = time.monotonic() - start
    result.devices = [p.locator("#questionnaire").get_attribute("data-tablet") for p in pages]
    for context in contexts:
        context.close()
    return result


def compare(engine: Engine, run: Stress) -> dict:
    """The database against the script: wrong answers, lost, duplicated, order, timing."""
    with read_only(engine) as s:
        responses = select(QuestionnaireResponse.item_id, QuestionnaireResponse.rating)
        stored = {item: rating for item, rating in s.execute(responses)}
        rows = s.execute(
            select(AnswerTap.device_id, AnswerTap.item_id, AnswerTap.rating, AnswerTap.made_at,
                   AnswerTap.outcome).order_by(AnswerTap.made_at)
        ).all()  # fmt: skip
    last = {tap.item: tap.rating for tap in run.taps}  # the script's taps are in time order
    wrong = sorted(i for i in last if stored.get(i) != last[i])
    lost = duplicated = 0
    in_order = True
    errors_ms: list[float] = []
    for tablet, device in enumerate(run.devices):
        script = [t for t in run.taps if t.tablet == tablet]
        kept = [r for r in rows if r.device_id == device]
        made = Counter((t.item, t.rating) for t in script)
        found = Counter((r.item_id, r.rating) for r in kept)
        lost += sum((made - found).values())
        duplicated += sum((found - made).values())
        in_order = in_order and [(t.item, t.rating) for t in script] == [
            (r.item_id, r.rating) for r in kept
        ]
        for tap, row in zip(script, kept, strict=False):
            at = aware(row.made_at).timestamp()
            errors_ms.append(1000 * max(at - tap.after, tap.before - at, 0.0))
    same_item_gaps = []  # between a tap and the next on the same item, from the other tablet
    for item in last:
        on_item = [t for t in run.taps if t.item == item]
        same_item_gaps += [b.before - a.after for a, b in itertools.pairwise(on_item)
                           if a.tablet != b.tablet]  # fmt: skip
    return {
        "taps": len(run.taps), "rows": len(rows), "reloads": run.reloads,
        "offline_spells": run.offline_spells, "offline_taps": run.offline_taps,
        "devices": len(set(run.devices)), "items_tapped": len(last),
        "older_taps_kept_out": sum(r.outcome == "older" for r in rows),
        "wrong_answers": len(wrong), "wrong_items": wrong, "lost": lost,
        "duplicated": duplicated, "in_order": in_order,
        "tap_time_error_ms_max": round(max(errors_ms, default=0.0), 1),
        "tap_time_error_ms_p50": round(sorted(errors_ms)[len(errors_ms) // 2], 1) if errors_ms else 0,
        "closest_cross_tablet_taps_on_one_item_ms": round(1000 * min(same_item_gaps, default=0), 1),
        "wall_s": round(run.wall_s, 1),
    }  # fmt: skip


def ok(counts: dict) -> bool:
    """Every item's stored answer is its last tap; every tap stored once, in order."""
    return (counts["wrong_answers"] == counts["lost"] == counts["duplicated"] == 0
            and counts["rows"] == counts["taps"] and counts["in_order"])  # fmt: skip


def prepare(url: str) -> str:
    """A migrated study with one participant whose session 1 is driven; its tablet token."""
    from hcsf.store import migrate
    from hcsf.store.db import make_engine, transaction
    from hcsf.store.participants import add_participant
    from hcsf.store.sessions import finish_session
    from hcsf.store.studies import ensure_study
    from hcsf.store.tablets import open_tablet
    from hcsf.study.assignment import assign
    from hcsf.study.schedule import start_session

    protocol = load_protocol(packaged_protocol_dir())
    engine = make_engine(url)
    migrate.upgrade(engine)
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "bench")
        add_participant(s, study.id, "P001", 3, "bench")
        assign(s, protocol, study, "P001", "bench")
        run = start_session(s, protocol, study, "P001", 1, "embedded", "bench")
        finish_session(s, run.id, "completed", 600.0, "bench")
        token = open_tablet(s, protocol, study, "P001", 1, "bench")
    engine.dispose()
    return token


def main() -> int:
    from playwright.sync_api import sync_playwright

    from hcsf.store.answers import asked_items
    from hcsf.store.db import make_engine
    from tests.bench.bench_tablets import free_port, start_server

    taps = int(sys.argv[1]) if len(sys.argv) > 1 else TAPS  # e.g. `bench_two_tablets.py 400 7`
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else SEED
    items = list(asked_items(load_protocol(packaged_protocol_dir()), 1))
    OUT.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="hcsf-bench-two-tablets-") as tmp:
        url = f"sqlite:///{Path(tmp) / 'study.sqlite'}"
        token = prepare(url)
        port = free_port()
        server = start_server(url, port)
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
                run = stress(browser, f"http://127.0.0.1:{port}/t/{token}", items, taps, seed)
                browser.close()
        finally:
            server.terminate()
            server.wait(20)
        engine = make_engine(url)
        counts = compare(engine, run)
        engine.dispose()
    result = {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cpus",
        "seed": seed,
        **counts,
    }
    (OUT / "two_tablets.json").write_text(json.dumps(result, indent=2), encoding="utf-8")
    print(json.dumps(result, indent=2))
    print("two tablets: " + ("every item holds its last tap; 0 lost, 0 duplicated"
                             if ok(counts) else "MISMATCH"))  # fmt: skip
    return 0 if ok(counts) else 1


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark: the study-day board (/participants) with 83 participants, server-side.

A real SQLite study of 83 participants (allocated by the protocol's method; the first 60 have
driven all three sessions and answered every questionnaire, the next 20 are part-way, one is
driving, two are not assigned yet), served by the real app under uvicorn on loopback. Times
the board's four queries (``study_board``) in-process, and the whole page (board, balance
table, template) as a logged-in GET over loopback: median and 95th percentile of ``--rounds``
requests after two warm-up requests (the first imports scipy for the balance table).

    .venv/bin/python tests/bench/bench_board.py [--participants 83] [--rounds 40]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
GOAL_MS = 300.0


def build(url: str, participants: int) -> None:
    """The study: registrations, allocations, runs and answers, one transaction each step."""
    from hcsf.protocol import load_protocol, packaged_protocol_dir
    from hcsf.services.participants import assign, register
    from hcsf.store import migrate
    from hcsf.store.accounts import add_experimenter
    from hcsf.store.answers import finish_questionnaire, save_answer
    from hcsf.store.db import make_engine, transaction
    from hcsf.store.models import Study
    from hcsf.store.sessions import finish_session
    from hcsf.study.schedule import start_session
    from tests.web.conftest import PASSWORD

    protocol = load_protocol(packaged_protocol_dir())
    engine = make_engine(url)
    migrate.upgrade(engine)
    with transaction(engine) as s:
        add_experimenter(s, "alice", PASSWORD, "bench", "Alice A.")
    for k in range(participants):
        code = f"P{k + 1:03d}"
        register(engine, protocol, code, 1 + k % 5, "alice")
        if k >= participants - 2:
            continue  # not assigned yet
        assign(engine, protocol, code, "alice")
        driven = 3 if k < 60 else 1 + k % 2
        with transaction(engine) as s:
            study = s.get(Study, protocol.study.id)
            for number in range(1, driven + 1):
                run = start_session(s, protocol, study, code, number, "embedded", "alice")
                if k == participants - 3 and number == driven:
                    continue  # the one driving now (left running)
                finish_session(s, run.id, "completed", 600.0, "alice")
                items = protocol.questionnaire.items_for(protocol.session(number).questionnaire)
                half = len(items) if k < 60 or number < driven else len(items) // 2
                for item in items[:half]:
                    save_answer(s, protocol, study.id, code, number, item.id, 3, None, "tablet")
                if half == len(items):
                    finish_questionnaire(s, protocol, study.id, code, number, "tablet")
    engine.dispose()


def measure(url: str, rounds: int) -> dict[str, float]:
    """The service's and the served page's times in ms (median, p95)."""
    import httpx
    from sqlalchemy import select

    from hcsf.context import settings_from
    from hcsf.protocol import load_protocol, packaged_protocol_dir
    from hcsf.services.board import study_board
    from hcsf.store.db import make_engine, read_only
    from hcsf.store.run_lock import RunLock
    from hcsf.store.session_models import SessionRun
    from hcsf.web.app import create_app
    from tests.web.conftest import log_in, uvicorn_thread

    protocol = load_protocol(packaged_protocol_dir())
    engine = make_engine(url)
    with read_only(engine) as s:
        running = s.scalars(select(SessionRun.id).where(SessionRun.status == "running")).all()
    locks = [RunLock(engine, run_id) for run_id in running]  # held as its runner holds it
    assert all(lock.acquire() for lock in locks)
    service = []
    for _ in range(rounds):
        t = time.perf_counter()
        board = study_board(engine, protocol)
        service.append((time.perf_counter() - t) * 1000)
    assert board.running and len(board.rows) > 0
    app = create_app(settings_from(database_url=url, protocol_dir=packaged_protocol_dir()))
    page = []
    with uvicorn_thread(app) as port, httpx.Client(base_url=f"http://127.0.0.1:{port}") as c:
        log_in(c)
        for _ in range(2):
            c.get("/participants").raise_for_status()
        for _ in range(rounds):
            t = time.perf_counter()
            response = c.get("/participants")
            page.append((time.perf_counter() - t) * 1000)
            response.raise_for_status()
        rows = response.text.count("<tr data-code=")
    for lock in locks:
        lock.release()
    engine.dispose()

    def p95(xs: list[float]) -> float:
        return sorted(xs)[max(0, round(0.95 * len(xs)) - 1)]

    return {"rows": rows, "service_median_ms": statistics.median(service),
            "service_p95_ms": p95(service), "page_median_ms": statistics.median(page),
            "page_p95_ms": p95(page)}  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=83)
    parser.add_argument("--rounds", type=int, default=40)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="hcsf-bench-board-") as folder:
        url = f"sqlite:///{Path(folder) / 'study.sqlite'}"
        t = time.perf_counter()
        build(url, args.participants)
        built = time.perf_counter() - t
        result = measure(url, args.rounds)
    result.update(participants=args.participants, build_s=round(built, 1), goal_ms=GOAL_MS)
    print(json.dumps(result, indent=2))
    ok = result["page_p95_ms"] <= GOAL_MS
    print(f"board page p95 {result['page_p95_ms']:.1f} ms: {'within' if ok else 'OVER'} the "
          f"{GOAL_MS:.0f} ms goal")  # fmt: skip
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

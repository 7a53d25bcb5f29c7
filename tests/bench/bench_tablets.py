"""Benchmark: 50 tablets answering whole questionnaires at once against `hcsf serve`, on SQLite.

Run with `make bench BENCH=tablets`. Each simulated tablet answers the questionnaire after
session 2 (the longest: 16 items) of its own participant through the JSON API, tap by tap,
pausing 1–3 s between taps (a brisk reader), and on the way: resends a tap with the same id
(a reply lost on the Wi-Fi), reloads its questionnaire, and changes an earlier answer.
Afterwards the database is counted against what every tablet last chose: every answer
there, once, with its last rating. Prints p50/p99 latency per answer (goal p99 ≤ 50 ms)
and writes out/bench/tablets.json.
"""

from __future__ import annotations

import asyncio
import json
import os
import platform
import random
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from datetime import UTC, datetime
from pathlib import Path

import httpx
from sqlalchemy import func, select

from hcsf.protocol import load_protocol, packaged_protocol_dir
from hcsf.store import migrate
from hcsf.store.db import make_engine, read_only, transaction
from hcsf.store.participants import add_participant
from hcsf.store.session_models import AnswerTap, QuestionnaireFinish, QuestionnaireResponse
from hcsf.store.sessions import finish_session
from hcsf.store.studies import ensure_study
from hcsf.store.tablets import open_tablet
from hcsf.study.assignment import assign
from hcsf.study.schedule import start_session

TABLETS = 50
SESSIONS = (1, 2)
"""Driven for every participant; the tablets answer the questionnaire after the last (16 items)."""
ANSWERED = (2,)
PAUSE_S = (1.0, 3.0)
"""Between two taps: a brisk participant (real ones read a statement for 3–6 s)."""
P_RETRY, P_RELOAD, P_CHANGE = 0.10, 0.05, 0.10
GOAL_P99_MS = 50.0
SEED = 14
OUT = Path(__file__).resolve().parents[2] / "out" / "bench"


def prepare(url: str) -> dict[tuple[str, int], str]:
    """A migrated study with `TABLETS` participants, sessions 1–2 driven; a tablet link each."""
    protocol = load_protocol(packaged_protocol_dir())
    engine = make_engine(url)
    migrate.upgrade(engine)
    tokens = {}
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "bench")
        for k in range(TABLETS):
            code = f"T{k:03d}"
            add_participant(s, study.id, code, 1 + k % 5, "bench")
            assign(s, protocol, study, code, "bench")
            for number in SESSIONS:
                run = start_session(s, protocol, study, code, number, "embedded", "bench")
                finish_session(s, run.id, "completed", 600.0, "bench")
                tokens[code, number] = open_tablet(s, protocol, study, code, number, "bench")
    engine.dispose()
    return tokens


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(url: str, port: int) -> subprocess.Popen:
    """`hcsf serve` as its own process, as a lab runs it."""
    env = {**os.environ, "HCSF_DATABASE_URL": url}
    command = [sys.executable, "-m", "hcsf.cli", "serve", "--port", str(port)]
    server = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            httpx.get(f"http://127.0.0.1:{port}/api/v1/openapi.json", timeout=2)
            return server
        except httpx.TransportError:
            if server.poll() is not None:
                raise RuntimeError(f"hcsf serve exited: {server.stderr.read().decode()}") from None
            time.sleep(0.1)
    server.kill()
    raise RuntimeError("hcsf serve did not start within 60 s")


async def again(request, tally: dict[str, int], tries: int = 5) -> httpx.Response:
    """Send as the tablet does: a dropped connection (a keep-alive closed by the server as the
    request left, say) is sent again, the same request with the same answer id."""
    for attempt in range(tries):
        try:
            return await request()
        except httpx.TransportError:
            if attempt == tries - 1:
                raise
            tally["resent_after_a_dropped_connection"] += 1
            await asyncio.sleep(0.2 * (attempt + 1))
    raise AssertionError("unreachable")


async def tablet(
    client: httpx.AsyncClient, token: str, number: int, rng: random.Random,
    latencies: list[float], tally: dict[str, int],
) -> dict[str, int]:  # fmt: skip
    """One tablet's questionnaire, tap by tap; returns the ratings it chose last."""
    headers = {"Authorization": f"Bearer {token}"}
    base = f"/api/v1/tablet/questionnaires/{number}"
    first = await again(lambda: client.get("/api/v1/tablet", headers=headers), tally)
    items = [i["id"] for i in first.json()["items"]]
    device = first.json()["device_id"]
    chosen: dict[str, int] = {}

    async def send(item: str, rating: int, answer_id: str) -> None:
        start = time.perf_counter()
        response = await again(lambda: client.put(f"{base}/answers/{item}", headers=headers,
                               json={"rating": rating, "answer_id": answer_id,
                                     "device_id": device, "age_ms": 0}), tally)  # fmt: skip
        latencies.append(time.perf_counter() - start)
        response.raise_for_status()

    for item in items:
        await asyncio.sleep(rng.uniform(*PAUSE_S))
        rating, answer_id = rng.randint(1, 5), uuid.uuid4().hex
        await send(item, rating, answer_id)
        chosen[item] = rating
        if rng.random() < P_RETRY:  # the reply was lost: the same tap again
            await send(item, rating, answer_id)
            tally["retries"] += 1
        if rng.random() < P_CHANGE and chosen:  # the participant changes an earlier answer
            earlier = rng.choice(list(chosen))
            chosen[earlier] = rng.randint(1, 5)
            await send(earlier, chosen[earlier], uuid.uuid4().hex)
            tally["changes"] += 1
        if rng.random() < P_RELOAD:  # a reload: the page comes back as it was
            state = (
                await again(lambda: client.get("/api/v1/tablet", headers=headers), tally)
            ).json()
            assert state["answers"] == chosen, (state["answers"], chosen)
            tally["reloads"] += 1
    (await again(lambda: client.post(f"{base}/finish", headers=headers), tally)).raise_for_status()
    return chosen


async def alone(base_url: str, token: str) -> list[float]:
    """The baseline, in the same run: one tablet alone, no pause, the questionnaire after
    session 1 (what this machine gives one answer with nobody else asking)."""
    latencies: list[float] = []
    tally = {"retries": 0, "changes": 0, "reloads": 0, "resent_after_a_dropped_connection": 0}
    async with httpx.AsyncClient(base_url=base_url, timeout=30) as client:
        for _ in range(3):  # three passes: the first taps are new, the later ones changes
            await answer_all(client, token, 1, latencies, tally)
    return latencies


async def answer_all(client, token: str, number: int, latencies: list[float], tally) -> None:
    headers = {"Authorization": f"Bearer {token}"}
    questionnaire = (await client.get("/api/v1/tablet", headers=headers)).json()
    items = [i["id"] for i in questionnaire["items"]]
    for k, item in enumerate(items):
        start = time.perf_counter()
        response = await client.put(f"/api/v1/tablet/questionnaires/{number}/answers/{item}",
                                    headers=headers,
                                    json={"rating": 1 + (k + len(latencies)) % 5,
                                          "answer_id": uuid.uuid4().hex, "age_ms": 0,
                                          "device_id": questionnaire["device_id"]})  # fmt: skip
        latencies.append(time.perf_counter() - start)
        response.raise_for_status()


async def run_tablets(base_url: str, tokens: dict[tuple[str, int], str]):
    rng = random.Random(SEED)
    latencies: list[float] = []
    tally = {"retries": 0, "changes": 0, "reloads": 0, "resent_after_a_dropped_connection": 0}
    limits = httpx.Limits(max_connections=TABLETS * 2)
    async with httpx.AsyncClient(base_url=base_url, timeout=30, limits=limits) as client:

        async def one(code: str) -> dict[tuple[str, int], dict[str, int]]:
            own = random.Random(rng.random())
            return {(code, n): await tablet(client, tokens[code, n], n, own, latencies, tally)
                    for n in ANSWERED}  # fmt: skip

        start = time.perf_counter()
        codes = sorted({code for code, _ in tokens})
        results = await asyncio.gather(*(one(code) for code in codes))
        wall = time.perf_counter() - start
    expected = {key: value for result in results for key, value in result.items()}
    return expected, latencies, tally, wall


def count(url: str, expected: dict[tuple[str, int], dict[str, int]]) -> dict[str, int]:
    """Lost, duplicated and wrong answers in the database against what the tablets chose
    (the questionnaires the 50 answered; the baseline's is not counted)."""
    engine = make_engine(url)
    with read_only(engine) as s:
        from hcsf.store.models import Participant

        codes = dict(s.execute(select(Participant.id, Participant.code)).all())
        stored: dict[tuple[str, int], dict[str, list[int]]] = {}
        for r in s.scalars(select(QuestionnaireResponse)):
            stored.setdefault((codes[r.participant_id], r.session), {}).setdefault(
                r.item_id, []
            ).append(r.rating)
        taps = s.scalar(select(func.count()).select_from(AnswerTap))
        finished = s.scalar(select(func.count()).select_from(QuestionnaireFinish))
    engine.dispose()
    lost = dup = wrong = 0
    for key, chosen in expected.items():
        for item, rating in chosen.items():
            got = stored.get(key, {}).get(item, [])
            lost += not got
            dup += max(0, len(got) - 1)
            wrong += bool(got) and got[-1] != rating
    rows = sum(len(v) for key in expected for v in stored.get(key, {}).values())
    return {"rows": rows, "expected": sum(len(c) for c in expected.values()), "lost": lost,
            "duplicated": dup, "wrong_rating": wrong, "taps": taps, "finished": finished}  # fmt: skip


def cpu_s(pid: int) -> float:
    """User + system CPU seconds a process has used (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def main() -> int:
    if len(sys.argv) > 1:  # e.g. `bench_tablets.py 0.2 1.0`: a stress run, five times the pace
        global PAUSE_S
        PAUSE_S = (float(sys.argv[1]), float(sys.argv[2]))
    OUT.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="hcsf-bench-tablets-") as tmp:
        url = f"sqlite:///{Path(tmp) / 'study.sqlite'}"
        tokens = prepare(url)
        port = free_port()
        server = start_server(url, port)
        load_before = os.getloadavg()
        try:
            baseline = asyncio.run(alone(f"http://127.0.0.1:{port}", tokens["T000", 1]))
            cpu_before = cpu_s(server.pid)
            expected, latencies, tally, wall = asyncio.run(
                run_tablets(f"http://127.0.0.1:{port}", tokens)
            )
            cpu = cpu_s(server.pid) - cpu_before
        finally:
            server.terminate()
            server.wait(20)
        load_after = os.getloadavg()
        counts = count(url, expected)
    p50, p99 = (1000 * percentile(latencies, q) for q in (0.50, 0.99))
    result = {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cpus",
        "python": platform.python_version(),
        "tablets": TABLETS, "questionnaires": list(ANSWERED), "pause_s": list(PAUSE_S),
        "requests": len(latencies), "wall_s": round(wall, 1), **tally,
        "p50_ms": round(p50, 1), "p99_ms": round(p99, 1), "max_ms": round(1000 * max(latencies), 1),
        "server_cpu_ms_per_request": round(1000 * cpu / len(latencies), 1),
        "goal_p99_ms": GOAL_P99_MS,
        "alone_p50_ms": round(1000 * percentile(baseline, 0.5), 1),
        "alone_p99_ms": round(1000 * percentile(baseline, 0.99), 1), "load_before": [round(x, 2) for x in load_before],
        "load_after": [round(x, 2) for x in load_after], **counts,
    }  # fmt: skip
    (OUT / "tablets.json").write_text(json.dumps(result, indent=2), encoding="utf-8")
    print(json.dumps(result, indent=2))
    ok = counts["lost"] == counts["duplicated"] == counts["wrong_rating"] == 0
    ok = ok and counts["rows"] == counts["expected"] and counts["finished"] == len(expected)
    print(f"answers: {'none lost or duplicated' if ok else 'MISMATCH'}; "
          f"p99 {p99:.1f} ms ({'meets' if p99 <= GOAL_P99_MS else 'misses'} the {GOAL_P99_MS:.0f} ms goal)")  # fmt: skip
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

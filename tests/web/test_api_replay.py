"""The replay's API against a real uvicorn server and SQLite file: a run's header, its steps in
windows (edges, empty beyond the end, the cap), a run still running, and 404 for a run that is
unknown or another study's."""

from __future__ import annotations

import httpx
import pytest

from hcsf.services.replay import WINDOW_MAX
from hcsf.store.db import transaction
from hcsf.store.replay import WINDOW_COLUMNS
from tests.store.helpers import make_run, old_study
from tests.web.conftest import TIMEOUT_S, log_in
from tests.web.replay_run import open_recording, participant, record_run
from tests.web.test_tablet import PROTOCOL

STEPS = 400
FAILURE = 250


@pytest.fixture
def client(server):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as c:
        log_in(c)
        yield c


@pytest.fixture
def run_id(server) -> int:
    participant(server.engine, PROTOCOL, "P001")
    return record_run(server.engine, PROTOCOL, "P001", 1, STEPS, failure_at=FAILURE, pause_at=100)


def test_the_header_names_the_run_its_events_and_the_window_rules(client, run_id):
    header = client.get(f"/api/v1/sessions/{run_id}").json()
    run = header["run"]
    assert (run["id"], run["code"], run["session"], run["status"], run["steps"]) == (
        run_id, "P001", 1, "completed", STEPS)  # fmt: skip
    assert run["control_rate_hz"] == PROTOCOL.study.control_rate_hz
    assert header["columns"] == list(WINDOW_COLUMNS) and header["window_max"] == WINDOW_MAX
    kinds = [(e["kind"], e["step"]) for e in header["events"]]
    assert ("out_of_track", FAILURE) in kinds and ("reset", FAILURE + 3) in kinds
    assert ("pause", 100) in kinds


def test_a_window_is_columns_of_the_asked_steps_with_their_heading(client, run_id):
    window = client.get(f"/api/v1/sessions/{run_id}/steps", params={"from": 240, "to": 260}).json()
    columns = window["columns"]
    assert (window["from"], window["to"], window["count"]) == (240, 260, 20)
    assert set(columns) == set(WINDOW_COLUMNS)
    assert columns["step"] == list(range(240, 260))
    assert all(len(v) == 20 for v in columns.values())
    assert columns["margin"][FAILURE - 240] < 0 < columns["margin"][0]
    assert set(columns["intervened"]) <= {0, 1}
    assert all(-3.1416 <= h <= 3.1416 for h in columns["heading"])


def test_the_edges_of_a_run_give_short_then_empty_windows_not_errors(client, run_id):
    def window(start, stop):
        response = client.get(
            f"/api/v1/sessions/{run_id}/steps", params={"from": start, "to": stop}
        )
        assert response.status_code == 200, response.text
        return response.json()

    assert window(0, 1)["columns"]["step"] == [0]
    assert window(STEPS - 5, STEPS + 100)["columns"]["step"] == list(range(STEPS - 5, STEPS))
    beyond = window(STEPS, STEPS + 1800)
    assert beyond["count"] == 0 and beyond["columns"]["t"] == []
    assert window(10, 10)["count"] == 0
    default = client.get(f"/api/v1/sessions/{run_id}/steps").json()
    assert (default["from"], default["to"], default["count"]) == (0, 1800, STEPS)


def test_bad_windows_are_refused_with_one_clear_line(client, run_id):
    too_big = client.get(
        f"/api/v1/sessions/{run_id}/steps", params={"from": 0, "to": WINDOW_MAX + 1}
    )
    assert too_big.status_code == 400
    assert too_big.json()["detail"] == (
        f"a window holds at most {WINDOW_MAX} steps; from=0 to={WINDOW_MAX + 1} asks for "
        f"{WINDOW_MAX + 1}: ask for it in smaller windows"
    )
    backwards = client.get(f"/api/v1/sessions/{run_id}/steps", params={"from": 50, "to": 10})
    assert backwards.status_code == 400 and "before from=50" in backwards.json()["detail"]
    negative = client.get(f"/api/v1/sessions/{run_id}/steps", params={"from": -1})
    assert (negative.status_code, negative.json()) == (
        422,
        {"detail": "query.from: Input should be greater than or equal to 0"},
    )


def test_an_unknown_run_or_another_studys_run_is_404(server, client, run_id):
    other = PROTOCOL.model_copy(update={"study": PROTOCOL.study.model_copy(update={"id": "other"})})
    with transaction(server.engine) as s:
        old_study(s, other)
    foreign = make_run(server.engine, "other", "Q001")
    for missing in (run_id + 1000, foreign):
        for path in (f"/api/v1/sessions/{missing}", f"/api/v1/sessions/{missing}/steps"):
            response = client.get(path)
            assert response.status_code == 404, path
            assert (
                response.json()["detail"]
                == f"no recorded run {missing} in study {PROTOCOL.study.id!r}"
            )


def test_a_run_still_running_gives_what_is_recorded_so_far(server, client):
    participant(server.engine, PROTOCOL, "P002")
    running, lock = open_recording(server.engine, PROTOCOL, "P002", 1, 90)
    try:
        header = client.get(f"/api/v1/sessions/{running}").json()
        window = client.get(f"/api/v1/sessions/{running}/steps", params={"from": 0, "to": 1800})
    finally:
        lock.release()
    assert (header["run"]["status"], header["run"]["steps"]) == ("running", 90)
    assert window.json()["count"] == 90 and window.json()["columns"]["step"][-1] == 89


def test_the_replay_needs_a_login_and_is_in_the_openapi_schema(server, run_id):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as anonymous:
        assert anonymous.get(f"/api/v1/sessions/{run_id}/steps").status_code == 401
        schema = anonymous.get("/api/v1/openapi.json").json()
    steps = schema["paths"]["/api/v1/sessions/{run_id}/steps"]["get"]
    assert {p["name"] for p in steps["parameters"]} == {"run_id", "from", "to"}
    assert {"200", "400", "401", "404"} <= set(steps["responses"])
    assert "/api/v1/sessions/{run_id}" in schema["paths"]

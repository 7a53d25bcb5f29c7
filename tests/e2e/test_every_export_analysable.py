"""Every export the platform can write is analysable.

Small simulated studies with a collision, resets, filter faults, a paused, an aborted and an
interrupted session (or one still ``running`` when exported) and a questionnaire left
unfinished, all made the platform's way (tests/e2e/analysable_study.py), are exported with
`hcsf export` and analysed with `hcsf analyze`: it exits 0, and stats.json names every session
that is not completed. One fixed plan runs in the fast lane; hypothesis draws more plans in
the slow one.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hcsf.cli import main
from hcsf.protocol import Protocol
from hcsf.safety.loading import load_monitor
from hcsf.sim.track_io import default_circuit

from .analysable_study import Made, Plan, Studio

pytestmark = pytest.mark.filterwarnings("ignore")

SESSIONS = 3  # the shipped protocol's
TIMES: list[tuple[float, Plan]] = []
"""Seconds and plan of every study the tests made, exported and analysed (the slowest is
reported by the slow test)."""


@pytest.fixture(scope="module")
def studio(protocol: Protocol) -> Studio:
    track = default_circuit()
    return Studio(protocol, track, load_monitor(track=track))


def export_and_analyse(made: Made, folder: Path) -> tuple[dict[str, pd.DataFrame], dict]:
    """`hcsf export` and `hcsf analyze` of the study; its files and stats.json."""
    export, report = folder / "export", folder / "report"
    assert main(["--db", made.url, "export", str(export)]) == 0
    analyse = ["analyze", str(export), "--out", str(report), "--no-static", "--quiet"]
    assert main(analyse) == 0
    files = {
        name: pd.read_csv(export / f"{name}.csv", keep_default_na=False)
        for name in ("sessions", "events", "responses")
    }
    files["steps"] = pd.read_parquet(export / "steps.parquet")
    return files, json.loads((report / "stats.json").read_text(encoding="utf-8"))


def code(number: int) -> str:
    return f"P{number:03d}"


def rows_of(frame: pd.DataFrame, pair: tuple[int, int]) -> pd.DataFrame:
    return frame[(frame["participant"] == code(pair[0])) & (frame["session"] == pair[1])]


def check_study(studio: Studio, plan: Plan, folder: Path) -> None:
    """Make, export and analyse ``plan``'s study and check that it holds what the plan says."""
    start = time.perf_counter()
    made = studio.make_study(plan, folder)
    files, stats = export_and_analyse(made, folder)
    TIMES.append((time.perf_counter() - start, plan))
    sessions = files["sessions"]
    status = {
        (int(p[1:]), s): st for p, s, st in sessions[["participant", "session", "status"]].values
    }
    assert status[plan.aborted] == "aborted"
    last = (plan.participants, SESSIONS)
    assert status[plan.interrupted] == (
        "interrupted" if plan.swept or plan.interrupted != last else "running"
    )
    assert status[plan.paused] == "completed" and made.results[plan.paused].pauses == 1
    assert not rows_of(files["steps"], plan.interrupted).empty  # its steps were kept
    # stats.json names exactly the sessions that are not completed, with their status
    excluded = {
        (e["participant"], e["session"], e["status"]) for e in stats["provenance"]["exclusions"]
    }
    expected = {(p, s, st) for p, s, st in sessions[["participant", "session", "status"]].values
                if st != "completed"}  # fmt: skip
    assert excluded == expected
    named = {(p, s) for p, s, _ in excluded}
    assert {
        (code(plan.aborted[0]), plan.aborted[1]),
        (code(plan.interrupted[0]), plan.interrupted[1]),
    } <= named
    # what the plan put in: a contact (negative gap) with its collision and reset, faults,
    # and a questionnaire left with items unanswered
    contact = files["steps"][files["steps"]["participant"] == code(plan.contact)]
    assert contact["opponent_distance"].min() < 0
    kinds = set(files["events"][files["events"]["participant"] == code(plan.contact)]["kind"])
    assert {"collision", "reset"} <= kinds
    assert rows_of(files["steps"], plan.faulty)["fault"].notna().any()
    assert status[plan.unfinished] == "completed"
    answered, asked = made.answers[plan.unfinished]
    assert 0 < answered < asked
    assert len(rows_of(files["responses"], plan.unfinished)) == answered


FIXED = Plan(seed=3, participants=2, paused=(1, 2), aborted=(2, 2), interrupted=(1, 3),
             unfinished=(1, 1), faulty=(2, 1), contact=2)  # fmt: skip


def test_a_study_with_everything_that_can_go_wrong_is_analysable(studio, tmp_path) -> None:
    check_study(studio, FIXED, tmp_path)


@st.composite
def plans(draw: st.DrawFn) -> Plan:
    """A plan: 2–3 participants, distinct sessions paused, aborted and interrupted, a
    completed one left unanswered in part, any session faulty, any participant in contact."""
    n = draw(st.integers(2, 3))
    pairs = [(p, s) for p in range(1, n + 1) for s in range(1, SESSIONS + 1)]
    paused, aborted, interrupted, unfinished = draw(st.permutations(pairs))[:4]
    return Plan(
        seed=draw(st.integers(0, 2**16)),
        participants=n,
        paused=paused,
        aborted=aborted,
        interrupted=interrupted,
        unfinished=unfinished,
        faulty=draw(st.sampled_from(pairs)),
        contact=draw(st.integers(1, n)),
        swept=draw(st.booleans()),
    )


EXAMPLES = 20


@pytest.mark.slow
def test_every_export_of_a_drawn_study_is_analysable(studio, tmp_path_factory) -> None:
    before = len(TIMES)

    @settings(max_examples=EXAMPLES, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
    @given(plans())
    def analysable(plan: Plan) -> None:
        check_study(studio, plan, tmp_path_factory.mktemp("study"))

    analysable()
    runs = TIMES[before:]
    assert len(runs) >= EXAMPLES
    slowest, plan = max(runs, key=lambda r: r[0])
    print(
        f"\n{len(runs)} studies generated, exported and analysed; slowest {slowest:.1f} s: {plan}"
    )

"""Whole simulated studies: `hcsf simulate-study` through the session runner, then export and analyze.

The end-to-end tests run the real command in its own process (with its spawned workers) on a
real SQLite file, then `hcsf export` and `hcsf analyze` on what it stored.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from sqlalchemy import select

from hcsf.protocol import Protocol
from hcsf.store.db import make_engine, read_only, transaction
from hcsf.store.models import Study
from hcsf.store.participants import add_participant
from hcsf.store.studies import ensure_study
from hcsf.study.responses import load_model
from hcsf.study.simulate import (
    Person,
    SimulationConfig,
    SimulationError,
    _init_worker,
    draw_people,
    register,
    rng_for,
    seed_for,
    simulate_participant,
)

ROOT = Path(__file__).resolve().parents[2]


def hcsf(*args: object, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """The `hcsf` command of this source tree, in a process of its own."""
    path = os.pathsep.join([str(ROOT / "platform"), str(ROOT / "analysis")])
    environ = {**os.environ, "PYTHONPATH": path, **(env or {})}
    return subprocess.run([sys.executable, "-m", "hcsf.cli", *map(str, args)], env=environ,
                          capture_output=True, text=True, timeout=900)  # fmt: skip


def test_people_are_drawn_from_the_skill_scale_the_same_way_for_a_seed(protocol) -> None:
    model = load_model()
    people = draw_people(protocol, model, 40, seed=7)
    assert [p.code for p in people[:3]] == ["P001", "P002", "P003"]
    assert {p.skill for p in people} <= {level.level for level in protocol.skill_scale.levels}
    assert people == draw_people(protocol, model, 40, seed=7)
    assert people != draw_people(protocol, model, 40, seed=8)
    assert draw_people(protocol, model, 10, seed=7) == people[:10]  # N does not reshuffle


def test_every_participant_session_and_purpose_has_its_own_stream() -> None:
    draws = {
        (p, s, k): rng_for(0, p, s, k).random() for p in (1, 2) for s in (1, 2) for k in (0, 1)
    }
    assert len(set(draws.values())) == len(draws)
    assert seed_for(5, 1, 2, 3) == seed_for(5, 1, 2, 3) != seed_for(6, 1, 2, 3)
    assert 1 <= seed_for(0, 0, 0, 0) < 2**31


def test_registration_assigns_in_code_order_from_the_seed(tmp_path, protocol) -> None:
    people = draw_people(protocol, load_model(), 9, seed=3)
    groups = []
    for name in ("a", "b"):
        cfg = SimulationConfig(url=f"sqlite:///{tmp_path / name}.sqlite", protocol_dir=None, seed=3)
        groups.append(register(cfg, protocol, people))
    assert groups[0] == groups[1]
    assert set(groups[0].values()) == set(protocol.condition_codes)


def test_a_database_that_holds_participants_is_refused_and_kept(tmp_path, protocol) -> None:
    url = f"sqlite:///{tmp_path / 'lab.sqlite'}"
    register(SimulationConfig(url=url, protocol_dir=None), protocol, [Person(1, "P001", 2)])
    engine = make_engine(url)
    with transaction(engine) as s:
        add_participant(s, ensure_study(s, protocol, "lab").id, "LAB7", 3, "lab")
    cfg = SimulationConfig(url=url, protocol_dir=None)
    with pytest.raises(SimulationError, match="already has 2 participants; simulate a study into"):
        register(cfg, protocol, draw_people(protocol, load_model(), 3, 0))
    with read_only(engine) as s:
        assert s.scalar(select(Study.id)) == protocol.study.id
    engine.dispose()


def test_the_command_refuses_bad_options_and_the_default_database(tmp_path) -> None:
    env = {"HCSF_DATA_DIR": str(tmp_path / "data")}
    done = hcsf("simulate-study", "--participants", "2", env=env)
    assert done.returncode == 2
    assert "name a new database with --db or HCSF_DATABASE_URL" in done.stderr
    assert not (tmp_path / "data").exists()
    db = ["--db", f"sqlite:///{tmp_path / 's.sqlite'}"]
    for args, message in (
        (["--participants", "0"], "--participants must be at least 1"),
        (["--participants", "2", "--minutes-scale", "0"], "--minutes-scale must be a positive"),
        (["--participants", "2", "--workers", "0"], "--workers must be at least 1"),
    ):
        done = hcsf(*db, "simulate-study", *args)
        assert done.returncode == 2 and message in done.stderr, done.stderr
        assert len(done.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_one_participants_error_is_reported_by_code_and_loses_nothing(tmp_path, protocol) -> None:
    """A participant the study does not know fails at the runner's start check, alone."""
    cfg = SimulationConfig(url=f"sqlite:///{tmp_path / 's.sqlite'}", protocol_dir=None,
                           minutes_scale=0.01)  # fmt: skip
    register(cfg, protocol, [Person(1, "P001", 2)])
    _init_worker(cfg)
    missing = simulate_participant(Person(2, "P002", 2))
    assert missing.code == "P002" and "no participant 'P002'" in missing.error
    assert missing.sessions == [] and missing.answers == 0
    stored = simulate_participant(Person(1, "P001", 2))
    assert stored.error is None
    assert [(n, status) for n, status, _, _ in stored.sessions] == [
        (1, "completed"), (2, "completed"), (3, "completed")
    ]  # fmt: skip
    assert stored.answers == 8 + 16 + 8


def _export(url: str, folder: Path) -> Path:
    done = hcsf("--db", url, "export", folder)
    assert done.returncode == 0, done.stderr
    return folder


@pytest.mark.slow
def test_simulate_study_export_and_analyze_end_to_end(tmp_path, protocol: Protocol) -> None:
    url = f"sqlite:///{tmp_path / 'sim.sqlite'}"
    done = hcsf("--db", url, "simulate-study", "--participants", 6, "--minutes-scale", 0.05,
                "--seed", 4, "--workers", 2)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "simulated 6 of 6 participants" in done.stdout
    assert "participants: 100%" in done.stderr  # the progress bar

    export = _export(url, tmp_path / "export")
    people = pd.read_csv(export / "participants.csv", keep_default_na=False)
    assert len(people) == 6 and set(people["group"]) <= set(protocol.condition_codes)
    sessions = pd.read_csv(export / "sessions.csv", keep_default_na=False)
    assert (sessions["status"] == "completed").all() and len(sessions) == 18
    for row in sessions.itertuples():
        expected = "unassisted" if row.session != 2 else people.set_index("participant").loc[
            row.participant, "group"]  # fmt: skip
        assert row.condition == expected
    steps = pd.read_parquet(export / "steps.parquet", columns=["participant", "session", "step"])
    counts = steps.groupby(["participant", "session"]).size()
    hz, scale = protocol.study.control_rate_hz, 0.05
    for number in protocol.session_numbers:
        want = round(protocol.session(number).duration_s * scale * hz)  # 450, 900, 450
        assert (counts.xs(number, level="session") == want).all()
    answers = pd.read_csv(export / "responses.csv", keep_default_na=False)
    per = answers.groupby(["participant", "session"]).size().unstack()
    assert (per[1] == 8).all() and (per[2] == 16).all() and (per[3] == 8).all()
    filter_items = {i.id for i in protocol.questionnaire.items_for(["filter"])}
    assert set(answers.loc[answers["item"].isin(filter_items), "session"]) == {2}
    assert answers["rating"].between(1, 5).all()

    report = tmp_path / "report"
    done = hcsf("analyze", export, "--out", report, "--no-static", "--quiet")
    assert done.returncode == 0, done.stderr
    records = json.loads((report / "stats.json").read_text(encoding="utf-8"))["records"]
    likert = {r["metric"] for r in records if r.get("measure") == "likert"}
    assert {"agency", "comfort", "trustworthiness"} <= likert
    assert (report / "index.html").exists()


KEYS = {
    "participants.csv": ["participant"],
    "sessions.csv": ["participant", "session"],
    "events.csv": ["participant", "session", "t", "kind"],
    "responses.csv": ["participant", "session", "item"],
    "steps.parquet": ["participant", "session", "step"],
}


def _content(export: Path) -> dict[str, pd.DataFrame]:
    """An export without what differs between two equal studies (clock times, latencies, and
    the order in which the workers' writes arrived), sorted by each file's key."""
    out = {}
    for name, key in KEYS.items():
        if name.endswith(".csv"):
            frame = pd.read_csv(export / name, keep_default_na=False)
        else:
            frame = pd.read_parquet(export / name).drop(columns=["latency_ms"])
            frame["participant"] = frame["participant"].astype(str)
        frame = frame.drop(columns=[c for c in frame if c.endswith("_at")])
        out[name] = frame.sort_values(key, kind="stable", ignore_index=True)
    return out


@pytest.mark.slow
def test_the_same_seed_gives_the_same_study_with_one_or_two_workers(tmp_path) -> None:
    contents = []
    for workers in (1, 2):
        url = f"sqlite:///{tmp_path / f'w{workers}.sqlite'}"
        done = hcsf("--db", url, "simulate-study", "--participants", 3, "--minutes-scale", 0.02,
                    "--seed", 11, "--workers", workers, "--quiet")  # fmt: skip
        assert done.returncode == 0, done.stderr
        contents.append(_content(_export(url, tmp_path / f"export{workers}")))
    for name, frame in contents[0].items():
        pd.testing.assert_frame_equal(frame, contents[1][name], check_like=False, obj=name)
    assert len(contents[0]["steps.parquet"]) == 3 * (180 + 360 + 180)

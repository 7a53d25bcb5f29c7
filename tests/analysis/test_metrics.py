"""The paper's metrics on small exports whose answers are known by hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hcsf_analysis.load import load_export
from hcsf_analysis.metrics import (
    MetricConfig,
    likert_items,
    likert_scores,
    session_metrics,
    step_measures,
)

from .exports import steps_frame, write_export


def _row(frame: pd.DataFrame, participant: str, session: int) -> pd.Series:
    return frame[(frame["participant"] == participant) & (frame["session"] == session)].iloc[0]


def test_incident_rates_per_minute_and_final_lap(tiny_export: Path) -> None:
    data = load_export(tiny_export)
    m = session_metrics(data)
    assert len(m) == 9
    p1 = _row(m, "P01", 1)
    assert p1["out_of_track_per_min"] == pytest.approx(1 / 5)
    assert p1["failures_per_min"] == pytest.approx(1 / 5)
    assert p1["final_lap_time"] == 88.0  # the last lap event of the session
    p3 = _row(m, "P03", 2)
    assert p3["out_of_track_per_min"] == pytest.approx(1 / 10)
    assert p3["failures_per_min"] == pytest.approx(2 / 10)
    assert _row(m, "P02", 2)["failures_per_min"] == 0.0
    assert np.isnan(_row(m, "P02", 2)["final_lap_time"])
    assert _row(m, "P03", 1)["group"] == "unassisted"


def test_collisions_are_normalised_by_minutes_near_the_opponent(tmp_path: Path) -> None:
    steps = steps_frame(n=1800)  # 60 s per session at 30 Hz
    near = (steps["session"] == 2) & (steps["step"] < 900)  # 30 s within 3 m
    steps.loc[near, "opponent_distance"] = 2.0
    events = "participant,session,t,kind,value\nP01,2,5.0,collision,\nP01,2,5.1,reset,\n"
    data = load_export(write_export(tmp_path / "e", events_csv=events, **{"steps.parquet": steps}))
    notes: list[str] = []
    m = session_metrics(data, notes=notes)
    s2 = _row(m, "P01", 2)
    assert s2["minutes_within"] == pytest.approx(0.5)
    assert s2["collisions_per_min_near_opponent"] == pytest.approx(1 / 0.5)
    assert np.isnan(_row(m, "P01", 1)["collisions_per_min_near_opponent"])  # never near: undefined
    assert any("never came within 3 m" in n for n in notes)


def test_ticks_in_contact_count_as_near_the_opponent(tmp_path: Path) -> None:
    """opponent_distance is a signed gap: a negative one (the cars overlap) is within 3 m, and
    a tick without an opponent (empty) is not."""
    steps = steps_frame(n=1800)
    s2 = steps["session"] == 2
    steps.loc[s2 & (steps["step"] < 450), "opponent_distance"] = -0.03  # 15 s in contact
    steps.loc[s2 & steps["step"].between(450, 899), "opponent_distance"] = 1.0  # 15 s near
    steps.loc[s2 & (steps["step"] >= 900), "opponent_distance"] = np.nan  # no opponent
    steps.loc[s2 & (steps["step"] < 450), "margin"] = -0.03
    events = "participant,session,t,kind,value\nP01,2,5.0,collision,\nP01,2,5.1,reset,\n"
    data = load_export(write_export(tmp_path / "e", events_csv=events, **{"steps.parquet": steps}))
    assert data.steps["opponent_distance"].min() == pytest.approx(-0.03)
    m = session_metrics(data)
    assert _row(m, "P01", 2)["minutes_within"] == pytest.approx(0.5)
    assert _row(m, "P01", 2)["collisions_per_min_near_opponent"] == pytest.approx(1 / 0.5)


def test_input_modification_and_difference_per_step() -> None:
    steps = steps_frame(n=4)
    steps["participant"] = steps["participant"].astype("category")
    steps.loc[1, ["steer", "throttle", "brake"]] = [0.4, 0.1, 0.0]  # u_h = (0.1, 0.5, 0)
    steps.loc[1, "intervened"] = True
    empty_events = pd.DataFrame(columns=["participant", "session", "t", "kind", "value"])
    s = step_measures(steps, empty_events)
    assert s.loc[1, "im"] == pytest.approx(np.hypot(0.3, 0.4))
    assert s.loc[0, "im"] == 0.0
    assert np.isnan(s.loc[0, "id"])  # no previous tick
    assert s.loc[1, "id"] == pytest.approx(0.3**2 + 0.4**2)  # squared L2 norm
    assert s.loc[2, "id"] == pytest.approx(0.3**2 + 0.4**2)
    assert s.loc[3, "id"] == 0.0
    assert np.isnan(s.loc[4, "id"])  # first tick of session 2


def _cubic_steps(n: int, a: float) -> pd.DataFrame:
    steps = steps_frame(n=n)
    steps = steps[steps["session"] == 1].copy()
    t = steps["t"].to_numpy()
    steps["x"] = a * t**3
    steps["y"] = 2.0 * t
    steps["z"] = 0.0
    steps["participant"] = steps["participant"].astype("category")
    return steps.reset_index(drop=True)


def test_jerk_of_a_cubic_path_is_six_a() -> None:
    steps = _cubic_steps(n=120, a=0.5)  # x = 0.5 t^3 (stays under the 5 m teleport limit)
    events = pd.DataFrame(columns=["participant", "session", "t", "kind", "value"])
    jerk = step_measures(steps, events)["jerk"].to_numpy()
    half = MetricConfig().jerk_window // 2
    assert np.isnan(jerk[:half]).all() and np.isnan(jerk[-half:]).all()
    np.testing.assert_allclose(jerk[half:-half], 3.0, rtol=1e-6)


def test_jerk_ignores_resets_and_teleports() -> None:
    steps = _cubic_steps(n=120, a=0.5)
    steps.loc[60:, "x"] -= 40.0  # teleport back 40 m at step 60
    events = pd.DataFrame(
        {
            "participant": ["P01"],
            "session": [1],
            "t": [30 / 30.0],
            "kind": ["reset"],
            "value": [np.nan],
        }
    )
    jerk = step_measures(steps, events)["jerk"].to_numpy()
    finite = jerk[np.isfinite(jerk)]
    np.testing.assert_allclose(finite, 3.0, rtol=1e-6)  # no spike anywhere
    h = MetricConfig().jerk_window // 2
    assert np.isnan(jerk[30 - h : 30 + h]).all()  # window crossing the reset
    assert np.isnan(jerk[60 - h : 60 + h]).all()  # window crossing the teleport
    assert np.isfinite(jerk[45])


def test_intervened_means_and_frequency(tmp_path: Path) -> None:
    steps = steps_frame(n=300)
    rows = (steps["session"] == 2) & (steps["step"] % 3 == 0)
    steps.loc[rows, "intervened"] = True
    steps.loc[rows, "steer"] = 0.3
    data = load_export(write_export(tmp_path / "e", **{"steps.parquet": steps}))
    s2 = _row(session_metrics(data), "P01", 2)
    assert s2["intervention_frequency"] == pytest.approx(1 / 3)
    assert s2["im_mean"] == pytest.approx(0.2 / 3)
    # an intervened tick changes steer by +0.2 from the tick before: I.D. = 0.04
    assert s2["id_mean_intervened"] == pytest.approx(0.04)
    # over all ticks 1..299: 199 of them change steer by ±0.2 (on and off the intervention)
    assert s2["id_mean"] == pytest.approx(199 * 0.04 / 299)
    assert _row(session_metrics(data), "P01", 1)["intervention_frequency"] == 0.0


def test_likert_scores_reverse_code_the_negated_item(tiny_export: Path) -> None:
    data = load_export(tiny_export)
    scores = likert_scores(data.responses, data.group_of())
    agency = scores[(scores["metric"] == "agency") & (scores["session"] == 2)].set_index(
        "participant"
    )
    assert agency.loc["P01", "score"] == 4.0  # (4 + (6 - 2)) / 2
    assert agency.loc["P02", "score"] == 3.5  # (3 + (6 - 2)) / 2
    assert agency.loc["P03", "group"] == "unassisted"
    items = likert_items(data.responses)
    assert set(items.columns) >= {"affirmative", "negated_reversed"}


def test_likert_score_needs_both_statements() -> None:
    responses = pd.DataFrame(
        {
            "participant": ["A", "A", "B"],
            "session": [1, 1, 1],
            "metric": ["comfort"] * 3,
            "polarity": ["affirmative", "negated", "affirmative"],
            "rating": [5, 1, 4],
        }
    )
    notes: list[str] = []
    scores = likert_scores(responses, pd.Series({"A": "hcsf", "B": "lrsf"}), notes)
    assert scores["participant"].tolist() == ["A"]
    assert scores["score"].tolist() == [5.0]
    assert "lack one of the two statements" in notes[0]


def test_missing_steps_and_events_leave_nan_and_notes(tmp_path: Path) -> None:
    data = load_export(write_export(tmp_path / "e", events_csv=None, **{"steps.parquet": None}))
    notes: list[str] = []
    m = session_metrics(data, notes=notes)
    assert m["im_mean"].isna().all() and m["failures_per_min"].isna().all()
    assert any("No steps" in n for n in notes) and any("No events.csv" in n for n in notes)


def test_sessions_not_completed_are_excluded(tmp_path: Path) -> None:
    from .exports import sessions_csv

    text = sessions_csv().replace("P02,2,lrsf,completed", "P02,2,lrsf,aborted")
    notes: list[str] = []
    m = session_metrics(load_export(write_export(tmp_path / "e", sessions_csv=text)), notes=notes)
    assert len(m) == 8
    assert "P02 s2 (aborted)" in notes[0]


def test_sessions_without_steps_are_noted_apart_from_never_near(tmp_path: Path) -> None:
    steps = steps_frame(n=60)
    steps = steps[steps["session"] != 3]  # P01 drove session 3 without recorded steps
    data = load_export(write_export(tmp_path / "e", **{"steps.parquet": steps}))
    notes: list[str] = []
    m = session_metrics(data, notes=notes)
    assert np.isnan(_row(m, "P01", 3)["im_mean"])
    assert any(n.startswith("7 session(s) have no steps") for n in notes)  # 9 minus 2
    assert any(n.startswith("2 session(s) never came within 3 m") for n in notes)


def test_without_sessions_csv_there_are_no_session_metrics_and_a_note(tmp_path: Path) -> None:
    data = load_export(write_export(tmp_path / "e", sessions_csv=None))
    notes: list[str] = []
    assert session_metrics(data, notes=notes).empty
    assert "No sessions.csv: no per-session metrics." in notes

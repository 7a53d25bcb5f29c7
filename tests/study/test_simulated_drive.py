"""Simulated sessions: filters in the loop, every tick and incident in export-format columns."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hcsf.safety.filters import make_filter
from hcsf.sim.core import CoreConfig, racing_line
from hcsf.sim.drivers import SyntheticDriver
from hcsf.study.simulated_drive import STEP_COLUMNS, drive


@pytest.fixture(scope="module")
def line(track):
    return racing_line(track, CoreConfig().ego, CoreConfig().line_grip)


def test_every_tick_of_every_car_is_recorded_in_export_columns(track, line) -> None:
    driver = SyntheticDriver(line, skill=1, n_cars=2, seed=3)
    filters = [make_filter("none", None), make_filter("none", None)]
    rec = drive(track, driver, filters, ["a", "b"], seconds=20.0, seed=1)
    steps = rec.steps
    assert rec.seconds == pytest.approx(20.0)
    assert list(steps.columns) == ["participant", "session", "step", "t", *STEP_COLUMNS]
    assert steps.groupby("participant").size().to_dict() == {"a": 600, "b": 600}
    assert (steps["session"] == 2).all()
    a = steps[steps["participant"] == "a"]
    np.testing.assert_array_equal(a["step"], np.arange(600))
    np.testing.assert_allclose(a["t"], np.arange(600) / 30.0)
    # No filter: the applied input is the human input, bit for bit, and never marked changed.
    human = steps[["human_steer", "human_throttle", "human_brake"]].to_numpy()
    np.testing.assert_array_equal(human, steps[["steer", "throttle", "brake"]].to_numpy())
    assert not steps["intervened"].any()
    assert steps[["q_human", "v"]].isna().all().all()
    assert np.isfinite(steps[["x", "y", "speed", "margin", "opponent_distance"]]).all().all()
    assert steps["speed"].max() > 20.0  # the drivers actually drive


@pytest.mark.slow  # a minute of failing drivers
def test_each_failure_is_one_incident_then_a_reset(track, line) -> None:
    driver = SyntheticDriver(line, skill=1, n_cars=3, seed=0)
    filters = [make_filter("none", None) for _ in range(3)]
    rec = drive(track, driver, filters, ["a", "b", "c"], seconds=120.0, seed=0)
    ev = rec.events
    assert list(ev.columns) == ["participant", "session", "t", "kind", "value"]
    failures = ev[ev["kind"].isin(["out_of_track", "collision"])]
    assert len(failures) >= 1  # skill-1 drivers fail about twice a minute
    resets = ev[ev["kind"] == "reset"]
    merged = failures.merge(resets, on=["participant", "t"], suffixes=("", "_reset"))
    assert len(merged) == len(failures)
    # At the tick of a failure the margin is negative; the car is then back on the road.
    steps = rec.steps.set_index(["participant", "step"])
    for p, t in failures[["participant", "t"]].itertuples(index=False):
        k = round(t * 30) - 1
        assert steps.loc[(p, k), "margin"] < 0.0
        assert steps.loc[(p, k + 1), "margin"] > 0.0
    laps = ev[ev["kind"] == "lap"]
    assert laps["value"].gt(60.0).all()


@pytest.mark.slow  # needs the smoke training run
def test_lrsf_passes_the_human_input_exactly_while_v_is_above_its_threshold(
    track, line, monitor
) -> None:
    driver = SyntheticDriver(line, skill=2, n_cars=1, seed=5)
    rec = drive(track, driver, [make_filter("lrsf", monitor)], ["a"], seconds=30.0, seed=2)
    s = rec.steps
    human = s[["human_steer", "human_throttle", "human_brake"]].to_numpy()
    applied = s[["steer", "throttle", "brake"]].to_numpy()
    above = (s["v"] > 0.0).to_numpy()
    np.testing.assert_array_equal(human[above], applied[above])
    assert not s.loc[above, "intervened"].any()
    assert s["intervened"].to_numpy()[~above].all()
    assert s["latency_ms"].gt(0).all()


@pytest.mark.slow  # needs the smoke training run
def test_the_same_seed_drives_the_same_session(track, line, monitor) -> None:
    def once() -> pd.DataFrame:
        driver = SyntheticDriver(line, skill=3, n_cars=1, seed=11)
        f = make_filter("hcsf", monitor, {"n_candidates": 200})
        return drive(track, driver, [f], ["a"], seconds=10.0, seed=4).steps.drop(
            columns="latency_ms"
        )

    pd.testing.assert_frame_equal(once(), once())


def test_bad_arguments_are_refused(track, line) -> None:
    driver = SyntheticDriver(line, skill=3, n_cars=1)
    with pytest.raises(ValueError, match="one participant code per filter"):
        drive(track, driver, [make_filter("none", None)], ["a", "b"], seconds=1.0)
    with pytest.raises(ValueError, match="at least one tick"):
        drive(track, driver, [make_filter("none", None)], ["a"], seconds=0.0)

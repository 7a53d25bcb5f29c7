"""warnings.csv: how early the watching monitor's rules fire before the unassisted failures."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hcsf.safety.filters import make_filter
from hcsf.safety.loading import monitor_expectation
from hcsf.safety.monitor import SafetyMonitor
from hcsf.sim.track_io import default_circuit
from hcsf.study.filter_eval import FilterRun, simulate_filters
from hcsf.study.warning_windows import (
    WARNING_COLUMNS,
    WINDOW_COLUMNS,
    Alarm,
    alarms_of,
    lead_times,
    warning_table,
)
from hcsf_analysis.metrics import step_measures

HZ = 30.0


def _watched_drive() -> tuple[pd.DataFrame, pd.DataFrame, float]:
    """One car for 12 s (360 ticks) failing at t = 10 s (after tick 299), reset there.

    V is negative on the last 45 ticks before the failure (1.5 s) and on ticks 30-59 (1 s,
    a false alarm 9 s before it); Q(x, u_human) = V - 0.2 everywhere except those 45 ticks,
    so HCSF's constraint Q >= 0.7·V is violated wherever V < 0.667 (V - 0.2 < 0.7 V).
    """
    k = np.arange(360)
    v = np.full(360, 2.0)
    v[255:300] = -0.5
    v[30:60] = -0.1
    v[150:200] = 0.5  # 0.5 - 0.2 = 0.3 < 0.35: HCSF's constraint violated, V > 0
    q = v - 0.2
    q[255:300] = v[255:300]  # equal: Q < 0.7·V holds for negative V (-0.5 < -0.35)
    steps = pd.DataFrame({"participant": "u-d0", "step": k, "t": k / HZ, "q_human": q, "v": v})
    events = pd.DataFrame(
        {"participant": ["u-d0", "u-d0"], "t": [10.0, 10.0], "kind": ["out_of_track", "reset"]}
    )
    return steps, events, 12.0


def test_windows_and_warning_time_count_the_right_ticks() -> None:
    steps, events, seconds = _watched_drive()
    alarms = {"v_nonpositive": Alarm("V <= 0", threshold=0.0), "h": Alarm("hcsf", gamma=0.7)}
    table = warning_table(steps, events, seconds, {"u-d0": "unassisted"}, alarms, skill=1)
    assert tuple(table.columns) == WARNING_COLUMNS
    v0 = table.set_index("alarm").loc["v_nonpositive"]
    # Lead of tick i is 10 - i/30: (0, 0.5] holds ticks 285-299, (0.5, 1] 270-284, (1, 2]
    # 240-269 (V < 0 on 255-269: half), (2, 4] 180-239 (none).
    assert [v0[c] for c in WINDOW_COLUMNS] == [1.0, 1.0, 0.5, 0.0]
    # Far: the 180 ticks 0-179 (lead > 4 s). The ticks after the reset have no failure
    # ahead but lie in the drive's last 4 s, where what follows is unknown: left out.
    assert v0["ticks_far"] == 180
    assert v0["share_far"] == pytest.approx(30 / 180)
    assert v0["warning_median_s"] == pytest.approx(10.0 - 255 / HZ)  # 1.5 s
    assert v0["failures"] == 1
    h = table.set_index("alarm").loc["h"]
    # HCSF also fires where 0 < V < 0.667 (ticks 150-199): 2-4 s window holds 180-199.
    assert h["share_2_4s"] == pytest.approx(20 / 60)
    assert h["share_far"] == pytest.approx((30 + 30) / 180)


def test_lead_times_stop_at_the_previous_reset_and_leave_the_unknown_end_out() -> None:
    t = np.arange(0, 20, 1.0)
    lead, known = lead_times(t, failures=np.array([5.0]), resets=np.array([5.0, 12.0]), end_s=20)
    assert lead[:5].tolist() == [5.0, 4.0, 3.0, 2.0, 1.0]
    assert np.isinf(lead[5:]).all()  # no failure after the reset at 5 s
    assert known[:16].all() and not known[16:].any()  # the last 4 s: unknown


@pytest.fixture(scope="module")
def run(smoke_monitor) -> FilterRun:
    track = default_circuit()
    monitor = SafetyMonitor.load(smoke_monitor, **monitor_expectation(track))
    conditions = {
        "hcsf": lambda: make_filter("hcsf", monitor, {"n_candidates": 200}),
        "lrsf": lambda: make_filter("lrsf", monitor, {"threshold": 0.0}),
        "unassisted": lambda: make_filter("none", monitor),
    }
    return simulate_filters(
        track, conditions, measures=step_measures, skills=(1,), minutes=0.5, drivers=2, seed=3
    )


def test_a_short_evaluation_with_the_smoke_monitor_writes_the_warning_rows(run) -> None:
    w = run.warnings
    assert list(zip(w["condition"], w["alarm"], strict=True)) == [
        ("unassisted", "v_nonpositive"),
        ("unassisted", "hcsf"),
        ("unassisted", "lrsf"),
    ]
    assert w["rule"].tolist() == ["V <= 0", "Q(x,u_human) < 0.7·V(x)", "V <= 0"]
    none = run.table[run.table["condition"] == "unassisted"].iloc[0]
    assert (w["failures"] == round(none["failures_per_min"] * none["minutes"])).all()
    assert w["failures"].iloc[0] > 0  # skill 1 fails within half a minute
    shares = w[[*WINDOW_COLUMNS, "share_far"]].to_numpy(float)
    assert np.all((shares[~np.isnan(shares)] >= 0) & (shares[~np.isnan(shares)] <= 1))
    # LRSF at threshold 0 is the "V <= 0" rule: the same figures.
    numbers = [*WINDOW_COLUMNS, "share_far", "ticks_far", "warning_median_s"]
    pd.testing.assert_series_equal(
        w.iloc[0][numbers], w.iloc[2][numbers], check_names=False, check_dtype=False
    )


def test_alarms_come_from_the_conditions_filters(smoke_monitor) -> None:
    monitor = SafetyMonitor.load(smoke_monitor, **monitor_expectation(default_circuit()))
    alarms = alarms_of(
        {
            "g9": make_filter("hcsf", monitor, {"gamma": 0.9, "n_candidates": 10}),
            "lr": make_filter("lrsf", monitor, {"threshold": 0.3}),
            "none": make_filter("none", monitor),
        }
    )
    assert alarms == {
        "v_nonpositive": Alarm("V <= 0", threshold=0.0),
        "g9": Alarm("Q(x,u_human) < 0.9·V(x)", gamma=0.9),
        "lr": Alarm("V <= 0.3", threshold=0.3),
    }
    nan = np.array([np.nan, 1.0])
    assert not alarms["lr"].fires(nan, nan).any()  # no Q, V logged: no alarm

"""The simulated trajectory study: conditions × skills and the γ ablation, through the CLI too.

The per-step measures are the analysis package's (``step_measures``), handed in as the CLI does.
"""

from __future__ import annotations

import csv

import numpy as np
import pandas as pd
import pytest

from hcsf.safety.filters import make_filter
from hcsf.safety.loading import load_monitor
from hcsf.study.filter_eval import (
    FILTER_COLUMNS,
    FILTER_EXTRA_COLUMNS,
    SWEEP_COLUMNS,
    Car,
    combined_metric,
    gamma_sweep,
    pooled_metrics,
    simulate_filters,
    warning_times,
)
from hcsf.study.simulated_drive import STEP_COLUMNS, DriveRecord
from hcsf_analysis.metrics import step_measures


def _record(ticks: int = 60) -> DriveRecord:
    """Two cars for 2 s: car a changed by 0.5 on steering every other tick, b untouched."""
    rows = []
    for p in ("a", "b"):
        for k in range(ticks):
            changed = p == "a" and k % 2 == 1
            row = dict.fromkeys(STEP_COLUMNS, 0.0)
            row.update(
                participant=p,
                session=2,
                step=k,
                t=k / 30.0,
                human_steer=0.5 if changed else 0.0,
                intervened=changed,
                x=10.0 * k / 30.0,
                opponent_distance=2.0 if k < 30 else 50.0,
                lap=0,
            )
            rows.append(row)
    steps = pd.DataFrame(rows)
    events = pd.DataFrame(
        {
            "participant": ["a", "a", "b", "b"],
            "session": [2, 2, 2, 2],
            "t": [1.0, 1.0, 1.5, 1.5],
            "kind": ["collision", "reset", "out_of_track", "reset"],
            "value": [np.nan] * 4,
        }
    )
    return DriveRecord(steps, events, ticks / 30.0)


def test_pooled_metrics_follow_the_papers_definitions() -> None:
    cars = [Car("a", "hcsf", skill=1), Car("b", "hcsf", skill=1)]
    m = pooled_metrics(_record(), cars, ("condition", "skill"), measures=step_measures).iloc[0]
    assert m["minutes"] == pytest.approx(4.0 / 60.0)  # two cars, 2 s each
    assert m["failures_per_min"] == pytest.approx(2 / (4.0 / 60.0))
    assert m["out_of_track_per_min"] == pytest.approx(1 / (4.0 / 60.0))
    # One collision over the 2 x 1 s spent within 3 m of the opponent.
    assert m["collisions_per_min_near_opponent"] == pytest.approx(1 / (2.0 / 60.0))
    assert m["intervention_rate"] == pytest.approx(30 / 120)
    assert m["im_mean"] == pytest.approx(0.5 * 30 / 120)
    # I.D. on intervened steps: the applied input did not change, so it is 0 there.
    assert m["id_mean"] == pytest.approx(0.0)
    assert m["jerk_mean"] == pytest.approx(0.0, abs=1e-6)  # constant speed, straight line


@pytest.mark.slow  # minutes of simulated driving
def test_every_condition_and_skill_gets_a_row(track, monitor) -> None:
    conditions = {
        "hcsf": lambda: make_filter("hcsf", monitor, {"n_candidates": 200}),
        "lrsf": lambda: make_filter("lrsf", monitor),
        "unassisted": lambda: make_filter("none", monitor),
    }
    lines: list[str] = []
    table = simulate_filters(
        track, conditions, measures=step_measures, skills=(1, 4), minutes=0.25, drivers=1, seed=7,
        progress=lines.append,
    ).table  # fmt: skip
    assert tuple(table.columns) == FILTER_COLUMNS + FILTER_EXTRA_COLUMNS
    assert (table["latency_p99_ms"] >= table["latency_median_ms"]).all()
    assert list(zip(table["condition"], table["skill"], strict=True)) == [
        ("hcsf", 1),
        ("hcsf", 4),
        ("lrsf", 1),
        ("lrsf", 4),
        ("unassisted", 1),
        ("unassisted", 4),
    ]
    assert table["minutes"].eq(0.25).all()
    none = table[table["condition"] == "unassisted"]
    assert none["intervention_rate"].eq(0.0).all() and none["im_mean"].eq(0.0).all()
    assert none["id_mean"].isna().all()  # no intervened steps to average over
    assert table["jerk_mean"].gt(0).all()
    assert len(lines) == 2
    again = simulate_filters(
        track, conditions, measures=step_measures, skills=(1, 4), minutes=0.25, drivers=1, seed=7
    ).table
    latency = ["latency_median_ms", "latency_p99_ms"]  # wall time: what a seed does not fix
    pd.testing.assert_frame_equal(table.drop(columns=latency), again.drop(columns=latency))


@pytest.mark.slow  # minutes of simulated driving
def test_conditions_are_compared_on_paired_drivers(track, monitor) -> None:
    # Two conditions with the same filter see the same people from the same scenes.
    same = {code: lambda: make_filter("none", monitor) for code in ("a", "b")}
    table = simulate_filters(
        track, same, measures=step_measures, skills=(1,), minutes=0.5, drivers=2, seed=3
    ).table
    values = table.drop(columns=["condition", "latency_median_ms", "latency_p99_ms"])
    pd.testing.assert_series_equal(values.iloc[0], values.iloc[1], check_names=False)
    assert table["failures_per_min"].iloc[0] > 0  # skill 1 fails within half a minute


@pytest.mark.slow  # minutes of simulated driving
def test_one_conditions_cars_do_not_change_anothers_drivers(track) -> None:
    # The unassisted rows are the same whatever the other condition's filter does (the
    # shipped monitor: LRSF at a 1 m threshold then changes how its cars drive).
    shipped = load_monitor()

    def table(other: str) -> pd.DataFrame:
        conditions = {
            "x": lambda: make_filter(other, shipped, {"threshold": 1.0}),
            "unassisted": lambda: make_filter("none", shipped),
        }
        return simulate_filters(
            track, conditions, measures=step_measures, skills=(2,), minutes=1.0, drivers=2, seed=5
        ).table

    with_lrsf, with_none = table("lrsf"), table("none")
    assert with_lrsf["intervention_rate"].iloc[0] > 0.01  # LRSF at threshold 1 m acts
    columns = ["failures_per_min", "jerk_mean", "intervention_rate"]
    pd.testing.assert_frame_equal(with_lrsf[columns].iloc[1:], with_none[columns].iloc[1:])


def test_warning_time_is_the_lead_of_the_first_intervention_since_the_last_reset() -> None:
    t = np.arange(300) / 30.0  # 10 s of one car
    acted = np.zeros(300, bool)
    acted[[15, 40, 45, 200]] = True  # at 0.5 s, 1.33 s, 1.5 s and 6.67 s
    steps = pd.DataFrame({"participant": "a", "t": t, "intervened": acted})
    events = pd.DataFrame(
        [
            ("a", 2.0, "out_of_track"),  # warned 1.5 s ahead (the intervention at 0.5 s)
            ("a", 2.0, "reset"),
            ("a", 4.0, "collision"),  # nothing since the reset at 2 s: not warned
            ("a", 4.0, "reset"),
            ("a", 7.0, "out_of_track"),  # warned 1/3 s ahead
            ("a", 7.0, "reset"),
        ],
        columns=["participant", "t", "kind"],
    )
    warn = warning_times(DriveRecord(steps, events, 10.0))
    assert warn["warned"].tolist() == [True, False, True]
    assert warn["warning_s"].tolist() == pytest.approx([1.5, 0.0, 1 / 3])


@pytest.mark.slow  # minutes of simulated driving
def test_gamma_sweep_has_one_row_per_gamma_and_the_combined_metric(track, monitor) -> None:
    sweep = gamma_sweep(
        track,
        lambda g: make_filter("hcsf", monitor, {"gamma": g, "n_candidates": 200}),
        measures=step_measures,
        gammas=(0.0, 0.5, 0.9),
        minutes=0.2,
    )
    assert tuple(sweep.columns[: len(SWEEP_COLUMNS)]) == SWEEP_COLUMNS
    assert sweep["gamma"].tolist() == [0.0, 0.5, 0.9]
    assert sweep["combined"].between(0.0, 3.0).all()


def test_combined_metric_normalises_each_column_then_sums() -> None:
    t = pd.DataFrame({"im_mean": [0.0, 1.0, 2.0], "id_mean": [4.0, 2.0, 0.0], "jerk_mean": 1.0})
    np.testing.assert_allclose(combined_metric(t), [1.0, 1.0, 1.0])


@pytest.mark.slow  # minutes of simulated driving
def test_cli_writes_filters_csv_and_page(run_cli, smoke_monitor, tmp_path) -> None:
    out = tmp_path / "eval"
    code, stdout, err = run_cli(
        "evaluate-filters", "--monitor", smoke_monitor, "--minutes", "0.1",
        "--skills", "2", "--drivers", "1", "--out", out,
    )  # fmt: skip
    assert code == 0, err
    with (out / "filters.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0])[: len(FILTER_COLUMNS)] == FILTER_COLUMNS
    assert [r["condition"] for r in rows] == ["hcsf", "lrsf", "unassisted"]
    assert "plotly" in (out / "filters.html").read_text(encoding="utf-8").lower()
    assert "Against the paper" in (out / "filters.html").read_text(encoding="utf-8")
    assert "failures_per_min" in stdout and "skill 2" in err
    warnings = pd.read_csv(out / "warnings.csv")
    assert warnings["condition"].eq("unassisted").all()
    assert warnings["alarm"].tolist() == ["v_nonpositive", "hcsf", "lrsf"]
    assert "warning windows (the monitor watching the unassisted drives)" in stdout
    assert "share_far" in stdout and "Warning windows" in (out / "filters.html").read_text()


@pytest.mark.slow  # simulated driving
def test_cli_drives_the_people_family_when_asked(run_cli, smoke_monitor, tmp_path) -> None:
    out = tmp_path / "eval"
    code, _, err = run_cli(
        "evaluate-filters", "--monitor", smoke_monitor, "--minutes", "0.05", "--skills", "1",
        "--drivers", "1", "--novices", "people", "--out", out,
    )  # fmt: skip
    assert code == 0, err
    rows = pd.read_csv(out / "filters.csv")
    assert rows["condition"].tolist() == ["hcsf", "lrsf", "unassisted"]
    assert "novices" in (out / "filters.html").read_text(encoding="utf-8")


@pytest.mark.slow  # minutes of simulated driving
def test_cli_gamma_sweep_writes_the_ablation(run_cli, smoke_monitor, tmp_path) -> None:
    out = tmp_path / "sweep"
    code, stdout, err = run_cli(
        "evaluate-filters", "--gamma-sweep", "--monitor", smoke_monitor, "--minutes", "0.05",
        "--out", out,
    )  # fmt: skip
    assert code == 0, err
    sweep = pd.read_csv(out / "gamma_sweep.csv")
    assert sweep["gamma"].round(1).tolist() == [round(0.1 * k, 1) for k in range(10)]
    for name in ("gamma_metrics.html", "gamma_combined.html", "gamma_sweep.txt"):
        assert (out / name).is_file(), name
    assert not list(out.glob("*.tmp"))  # each file written whole (hcsf.files.write_atomic)
    assert "combined" in stdout and "rises with" in stdout


@pytest.mark.slow  # minutes of simulated driving
def test_cli_gamma_sweep_with_synthetic_drivers_says_who_drove(
    run_cli, smoke_monitor, tmp_path
) -> None:
    out = tmp_path / "sweep"
    code, stdout, err = run_cli(
        "evaluate-filters", "--gamma-sweep", "--sweep-driver", "synthetic:2", "--drivers", "2",
        "--monitor", smoke_monitor, "--minutes", "0.05", "--out", out,
    )  # fmt: skip
    assert code == 0, err
    sweep = pd.read_csv(out / "gamma_sweep.csv")
    assert sweep["minutes"].round(3).eq(0.1).all()  # two drivers x 0.05 min at every γ
    assert "sweep driver: synthetic:2, 2 drivers per γ" in stdout
    assert "sweep driver: synthetic:2, 2 drivers per γ" in (out / "gamma_sweep.txt").read_text()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--skills", "0,9"), "--skills must name levels 1-5"),
        (("--skills", "one"), "--skills must be comma-separated integers"),
        (("--minutes", "0"), "--minutes must be > 0"),
        (("--drivers", "0"), "--drivers must be >= 1"),
        (("--gamma-sweep", "--sweep-driver", "human"), "--sweep-driver must be overtaking or"),
        (("--gamma-sweep", "--sweep-driver", "synthetic:7"), "--sweep-driver must be"),
        (("--sweep-driver", "synthetic:1"), "--sweep-driver applies only with --gamma-sweep"),
        (("--novices", "robots"), "--novices must be one of synthetic, people"),
        (("--driver-mix", "mix.toml"), "--driver-mix applies only with --novices people"),
    ],
)
def test_cli_refuses_bad_options(run_cli, args, message) -> None:
    code, _, err = run_cli("evaluate-filters", *args)  # refused before any monitor loads
    assert code == 2
    assert message in err and err.count("\n") == 1


@pytest.mark.parametrize(
    ("mix", "message"),
    [
        (
            "[skill.1]\ncorners = { clean = 0.5, late_brake = 0.4 }\n"
            + "".join(f"[skill.{k}]\ncorners = {{ clean = 1.0 }}\n" for k in (2, 3, 4, 5)),
            "skill 1's corner mix sums to 0.9, not 1",
        ),
        ("[skill.1]\ncorners = { clean = 1.0 }\n", "skill 2 has no mix"),
    ],
)
def test_cli_refuses_a_driver_mix_that_cannot_be_used(run_cli, tmp_path, mix, message) -> None:
    path = tmp_path / "mix.toml"
    path.write_text(mix, encoding="utf-8")
    code, _, err = run_cli("evaluate-filters", "--novices", "people", "--driver-mix", path)
    assert code == 2
    assert message in err and err.count("\n") == 1


def test_cli_refuses_a_missing_or_foreign_monitor(run_cli, tmp_path) -> None:
    code, _, err = run_cli("evaluate-filters", "--monitor", tmp_path / "nope.safetensors")
    assert code == 2 and "cannot read monitor file" in err
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a monitor")
    code, _, err = run_cli("evaluate-filters", "--monitor", bad)
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1


@pytest.mark.slow  # minutes of simulated driving
def test_gamma_sweep_cars_start_from_the_same_scene(track) -> None:
    # With filters that never intervene, every γ row is the same drive.
    sweep = gamma_sweep(
        track, lambda g: make_filter("none", None), measures=step_measures,
        gammas=(0.1, 0.5, 0.9), minutes=0.3,
    )  # fmt: skip
    for col in ("im_mean", "id_mean", "jerk_mean", "failures_per_min"):
        assert sweep[col].nunique() == 1, col


@pytest.mark.slow  # minutes of simulated driving
def test_gamma_sweep_with_synthetic_drivers_gives_each_person_every_gamma(track) -> None:
    # Two skill-1 people, each at both γ: with filters that never act, the rows are equal.
    sweep = gamma_sweep(
        track, lambda g: make_filter("none", None), measures=step_measures,
        gammas=(0.1, 0.9), minutes=0.5, skill=1, drivers=2,
    )  # fmt: skip
    assert sweep["gamma"].tolist() == [0.1, 0.9]
    assert sweep["minutes"].tolist() == [1.0, 1.0]  # two drivers x 0.5 min per γ
    for col in ("im_mean", "jerk_mean", "failures_per_min"):
        assert sweep[col].nunique() == 1, col
    alone = gamma_sweep(
        track, lambda g: make_filter("none", None), measures=step_measures,
        gammas=(0.1,), minutes=0.5,
    )  # fmt: skip
    assert alone["jerk_mean"].iloc[0] != sweep["jerk_mean"].iloc[0]  # not the overtaking policy


def test_the_protocol_sets_the_studys_filters_and_defaults(protocol, monitor) -> None:
    from hcsf.safety.filters import HCSFFilter, LRSFFilter, UnassistedFilter
    from hcsf.study.filter_eval import assisted_minutes, protocol_filters, protocol_hcsf_at

    assert assisted_minutes(protocol) == 10.0  # session 2, driven with the assigned filter
    factories = protocol_filters(protocol, monitor)
    assert list(factories) == protocol.condition_codes
    built = {code: make() for code, make in factories.items()}
    assert [type(f) for f in built.values()] == [HCSFFilter, LRSFFilter, UnassistedFilter]
    assert built["hcsf"] is not factories["hcsf"]()  # a fresh filter per car
    swept = protocol_hcsf_at(protocol, monitor)(0.3)
    assert isinstance(swept, HCSFFilter) and swept.params.gamma == 0.3
    assert swept.params.n_candidates == protocol.condition("hcsf").candidates == 2000

"""The simulated filter study's tables read and reported: the paper's claims, pages, files."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd

from hcsf_analysis.filter_report import (
    format_checks,
    hcsf_against_paper,
    outputs,
    sweep_against_paper,
)

KINDS = {"hcsf": "hcsf", "lrsf": "lrsf", "unassisted": "none"}
"""The shipped protocol's conditions: code → filter kind."""


def test_the_paper_check_reads_the_table() -> None:
    rows = []
    for skill in (1, 2, 3):
        rows += [
            dict(condition="hcsf", skill=skill, failures_per_min=0.05, im_mean=0.18,
                 intervention_rate=0.30, id_mean=0.01, jerk_mean=10.0),
            dict(condition="lrsf", skill=skill, failures_per_min=0.1, im_mean=0.30,
                 intervention_rate=0.20, id_mean=0.05, jerk_mean=12.0),
            dict(condition="unassisted", skill=skill, failures_per_min=1.0, im_mean=0.0,
                 intervention_rate=0.0, id_mean=np.nan, jerk_mean=11.0),
        ]  # fmt: skip
    checks = hcsf_against_paper(pd.DataFrame(rows), KINDS)
    assert [met for _, met, _ in checks] == [True, True, True, True, True, True]
    only_hcsf = pd.DataFrame([r for r in rows if r["condition"] == "hcsf"])
    assert [met for _, met, _ in hcsf_against_paper(only_hcsf, KINDS)] == [None] * 6
    # A lab's second HCSF condition (found by its filter kind) is checked in its own right.
    slow = [{**r, "condition": "hcsf_g09", "failures_per_min": 0.5} for r in rows[::3]]
    four = hcsf_against_paper(pd.DataFrame(rows + slow), {**KINDS, "hcsf_g09": "hcsf"})
    assert len(four) == 12
    cut = {claim: met for claim, met, _ in four if "cuts failures" in claim}
    assert cut == {
        "[hcsf vs unassisted] HCSF cuts failures/min by >= 90% against unassisted (skill <= 3)": True,
        "[hcsf_g09 vs unassisted] HCSF cuts failures/min by >= 90% against unassisted (skill <= 3)": False,
    }


def test_the_ablation_trend_is_read_from_the_sweep_by_spearmans_sign() -> None:
    gammas = [round(0.1 * k, 1) for k in range(10)]
    sweep = pd.DataFrame(
        {
            "gamma": gammas,
            "im_mean": np.linspace(0.1, 0.3, 10),
            "id_mean": np.linspace(0.02, 0.01, 10),
            "jerk_mean": [5.0] * 10,
        }
    )
    checks = sweep_against_paper(sweep)
    assert [(claim, met) for claim, met, _ in checks] == [
        ("I.M. rises with γ", True),
        ("I.D. falls with γ", True),
        ("jerk falls with γ", None),
    ]
    assert checks[2][2] == "the same value at every γ"
    assert sweep_against_paper(sweep.head(2))[0][1:] == (None, "too few γ values")
    assert format_checks(checks).splitlines()[2].startswith("[    n/a] jerk falls with γ")


def test_the_outputs_are_rendered_from_the_tables() -> None:
    sweep = pd.DataFrame(
        {
            "gamma": [0.0, 0.5, 0.9],
            "im_mean": [0.1, 0.2, 0.3],
            "id_mean": [0.03, 0.02, 0.01],
            "jerk_mean": [6.0, 5.0, 4.0],
            "combined": [1.0, 1.5, 1.0],
        }
    )
    files = outputs(None, sweep, {"track": "hcsf-ring"}, kinds=KINDS)
    assert list(files) == [
        "gamma_sweep.csv",
        "gamma_metrics.html",
        "gamma_combined.html",
        "gamma_sweep.txt",
    ]
    pd.testing.assert_frame_equal(pd.read_csv(io.StringIO(files["gamma_sweep.csv"])), sweep)
    assert "[    met] I.M. rises with γ" in files["gamma_sweep.txt"]
    assert files["gamma_metrics.html"].startswith("<!doctype html>")

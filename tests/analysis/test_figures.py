"""Figure builders: the paper's box whiskers, significance brackets, reduced distributions."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hcsf_analysis.figures import (
    ECDF_POINTS,
    _box_stats,
    ablation_figures,
    box_figure,
    distribution_figures,
    filter_specific_figure,
    lap_time_figure,
    likert_figure,
)
from hcsf_analysis.labels import MetricLabels
from hcsf_analysis.procedure import _record

from .exports import paper_conditions

PAPER = paper_conditions()


def test_whiskers_reach_the_furthest_point_within_one_and_a_half_sd() -> None:
    values = np.array([1.0, 2.0, 2.0, 3.0, 3.0, 3.0, 4.0, 4.0, 5.0, 30.0])
    st = _box_stats(values)
    q1, q3 = np.quantile(values, [0.25, 0.75])
    sd = values.std(ddof=1)
    assert st["q1"] == q1 and st["q3"] == q3
    assert st["upperfence"] == values[values <= q3 + 1.5 * sd].max()
    assert st["upperfence"] < 30.0  # the outlier lies beyond the whisker
    assert st["lowerfence"] == 1.0


def _frame() -> pd.DataFrame:
    rng = np.random.default_rng(0)
    rows = [
        {"participant": f"{g}{i}", "group": g, "session": 2, "im_mean": rng.normal(m, 0.1)}
        for g, m in (("hcsf", 0.2), ("lrsf", 0.6), ("unassisted", 0.0))
        for i in range(10)
    ]
    return pd.DataFrame(rows)


def test_box_figure_draws_one_bracket_per_significant_pair() -> None:
    records = [
        _record(
            metric="agency",
            measure="im_mean",
            test="tukey",
            session=2,
            a="hcsf",
            b="lrsf",
            p=0.004,
            diff=-0.4,
        ),
        _record(
            metric="agency",
            measure="im_mean",
            test="tukey",
            session=2,
            a="hcsf",
            b="unassisted",
            p=0.3,
            diff=0.2,
        ),
    ]
    fig = box_figure(_frame(), "im_mean", records, "I.M.", "I.M.", conditions=PAPER)
    assert len(fig.layout.shapes) == 3  # one bracket: two ticks and a bar
    assert _marks(fig) == ["**"]
    assert "whiskers" in _captions(fig)[0]
    assert [t.name for t in fig.data if t.type == "box"] == ["HCSF", "LRSF", "None"]
    assert box_figure(_frame(), "im_mean", records, "x", "y", session=1, conditions=PAPER) is None


def test_distributions_are_reduced_whatever_the_number_of_steps() -> None:
    n = 20_000
    rng = np.random.default_rng(1)
    steps = pd.DataFrame(
        {
            "participant": np.repeat(["a", "b"], n // 2),
            "group": np.repeat(["hcsf", "lrsf"], n // 2),
            "session": 2,
            "intervened": rng.random(n) < 0.3,
            "im": np.abs(rng.normal(size=n)),
            "id": rng.random(n),
            "jerk": rng.random(n) + 0.1,
        }
    )
    figs = distribution_figures(steps, conditions=PAPER)
    assert set(figs) == {"im_histogram", "im_ecdf", "id_ecdf", "jerk_ecdf"}
    assert all(len(t.x) == ECDF_POINTS for t in figs["im_ecdf"].data)
    assert sum(len(t.x) for t in figs["im_histogram"].data) == 2 * 40
    assert figs["im_ecdf"].data[0].y[-1] == 1.0
    assert distribution_figures(steps.assign(session=1), conditions=PAPER) == {}


def test_likert_figure_has_sessions_and_change() -> None:
    rows = [
        {
            "participant": f"{g}{i}",
            "group": g,
            "session": s,
            "metric": "agency",
            "score": 2.0 + s * (g == "hcsf") + 0.1 * i,
        }
        for g in ("hcsf", "lrsf", "unassisted")
        for i in range(4)
        for s in (1, 2)
    ]
    fig = likert_figure(pd.DataFrame(rows), "agency", [], conditions=PAPER)
    assert [a.text for a in fig.layout.annotations] == ["Session 1", "Session 2", "Change (2 − 1)"]
    assert fig.layout.title.text == "Agency: Likert score per group"  # no label: the id in words
    named = MetricLabels({"agency": "Sense of control"})  # the questionnaire's label
    fig = likert_figure(pd.DataFrame(rows), "agency", [], conditions=PAPER, names=named)
    assert fig.layout.title.text == "Sense of control: Likert score per group"
    assert likert_figure(pd.DataFrame(rows), "comfort", [], conditions=PAPER) is None
    # Both session panels show the scale's own range with ticks 1..5 only, whatever the data.
    assert fig.layout.yaxis.range == fig.layout.yaxis2.range == (0.75, 5.25)
    assert list(fig.layout.yaxis.tickvals) == list(fig.layout.yaxis2.tickvals) == [1, 2, 3, 4, 5]
    # The change panel is labelled as a difference and has a zero line.
    assert fig.layout.yaxis3.title.text == "Δ score (session 2 − 1)"
    assert fig.layout.yaxis3.zeroline and min(fig.layout.yaxis3.range) < 0
    assert any(sh.y0 == sh.y1 == 0 for sh in fig.layout.shapes)


def test_likert_brackets_sit_above_the_scale_in_every_session_panel() -> None:
    rows = [
        {
            "participant": f"{g}{i}",
            "group": g,
            "session": s,
            "metric": "agency",
            "score": 1.5 + s + 0.1 * i,
        }
        for g in ("hcsf", "lrsf")
        for i in range(4)
        for s in (1, 2)
    ]
    sig = _record(
        metric="agency",
        measure="likert",
        test="tukey",
        session=2,
        a="hcsf",
        b="lrsf",
        p=0.01,
        diff=0.5,
    )
    fig = likert_figure(pd.DataFrame(rows), "agency", [sig], conditions=PAPER)
    assert _marks(fig) == ["*"]
    bar = [sh for sh in fig.layout.shapes if sh.y0 == sh.y1 and sh.y0 > 0]
    assert bar and all(sh.y0 > 5 for sh in bar)  # above the top of the scale
    assert fig.layout.yaxis.range == fig.layout.yaxis2.range  # still one range for both
    assert fig.layout.yaxis.range[1] > bar[0].y0
    assert list(fig.layout.yaxis.tickvals) == [1, 2, 3, 4, 5]


def test_ablation_combined_metric_is_the_sum_of_normalised_measures() -> None:
    ablation = pd.DataFrame(
        {
            "gamma": [0.0, 0.5, 0.9],
            "im_mean": [0.1, 0.2, 0.3],
            "id_mean": [0.3, 0.2, 0.1],
            "jerk_mean": [9.0, 5.0, 1.0],
        }
    )
    figs = ablation_figures(ablation)
    combined = figs["gamma_combined"].data[0]
    np.testing.assert_allclose(combined.y, [2.0, 1.5, 1.0])  # (0+1+1), (.5+.5+.5), (1+0+0)
    assert ablation_figures(ablation.iloc[:0]) == {}


def test_lap_time_figure_covers_three_sessions() -> None:
    metrics = pd.DataFrame(
        {
            "group": ["hcsf"] * 3 + ["lrsf"] * 3,
            "session": [1, 2, 3] * 2,
            "final_lap_time": [190.0, 170.0, 180.0, 192.0, 175.0, 181.0],
        }
    )
    fig = lap_time_figure(metrics, conditions=PAPER)
    assert list(fig.layout.xaxis.ticktext) == ["Session 1", "Session 2", "Session 3"]
    assert fig.data[1].y[1] == pytest.approx(175.0)
    assert "SEM" in _captions(fig)[0] and "SEM" in fig.layout.yaxis.title.text


def test_lap_time_brackets_come_from_the_tukey_records_of_each_session() -> None:
    metrics = pd.DataFrame(
        {
            "group": ["hcsf"] * 3 + ["lrsf"] * 3 + ["unassisted"] * 3,
            "session": [1, 2, 3] * 3,
            "final_lap_time": [190.0, 170.0, 180.0, 192.0, 175.0, 181.0, 195, 190, 185],
        }
    )
    records = [
        _record(
            metric="performance",
            measure="final_lap_time",
            test="tukey",
            session=2,
            a="hcsf",
            b="unassisted",
            p=0.024,
            diff=-20.0,
        ),
        _record(
            metric="performance",
            measure="final_lap_time",
            test="tukey",
            session=2,
            a="lrsf",
            b="unassisted",
            p=0.009,
            diff=-15.0,
        ),
        _record(
            metric="over_reliance",
            measure="final_lap_time",
            test="tukey",
            session=3,
            a="hcsf",
            b="unassisted",
            p=0.0004,
            diff=-5.0,
        ),
        _record(
            metric="performance",
            measure="final_lap_time",
            test="tukey",
            session=1,
            a="hcsf",
            b="lrsf",
            p=0.4,
            diff=-2.0,
        ),
    ]
    fig = lap_time_figure(metrics, records, conditions=PAPER)
    assert sorted(_marks(fig)) == ["*", "**", "***"]
    # Session 2's brackets span its bars (x near 1), session 3's near x = 2.
    xs = sorted(a.x for a in fig.layout.annotations if a.text in ("*", "**", "***"))
    assert 0.6 < xs[0] < 1.4 and 0.6 < xs[1] < 1.4 and 1.6 < xs[2] < 2.4


def test_collision_legend_shows_every_group_colour_in_both_sessions() -> None:
    from hcsf_analysis.figures import robustness_figures

    metrics = pd.DataFrame(
        [
            {
                "participant": f"{g}{i}",
                "group": g,
                "session": s,
                "minutes": 2.0,
                "collision": i,
                "out_of_track_per_min": 0.1 * i,
                "failures_per_min": 0.2 * i,
                "collisions_per_min_near_opponent": 0.3 * i + s,
            }
            for g in ("hcsf", "lrsf", "unassisted")
            for i in range(3)
            for s in (1, 2)
        ]
    )
    figs = robustness_figures(metrics, [], conditions=PAPER)
    for name in ("collisions_per_min_near_opponent", "failures_per_min"):
        shown = [t for t in figs[name].data if t.type == "bar" and t.showlegend is not False]
        colours = {
            t.marker.color
            for t in shown
            if "collision" in t.name.lower() or name == "collisions_per_min_near_opponent"
        }
        assert len(colours) == 6, name  # three groups × two session shades
        assert "SEM" in figs[name].layout.yaxis.title.text


def _marks(fig) -> list[str]:
    """The significance stars drawn on ``fig``."""
    return [a.text for a in fig.layout.annotations if a.text and set(a.text) == {"*"}]


def _captions(fig) -> list[str]:
    return [a.text for a in fig.layout.annotations if a.xref == "paper" and a.yref == "paper"]


def test_filter_specific_panels_carry_the_questionnaires_labels() -> None:
    rows = [
        {"participant": f"{g}{i}", "group": g, "session": 2, "metric": m, "score": 3.0 + 0.1 * i}
        for m in ("trustworthiness", "competence")
        for g in ("hcsf", "lrsf")
        for i in range(3)
    ]
    named = MetricLabels({"trustworthiness": "Trust in the assistant"})
    fig = filter_specific_figure(pd.DataFrame(rows), [], conditions=PAPER, names=named)
    assert [a.text for a in fig.layout.annotations] == ["Trust in the assistant", "Competence"]

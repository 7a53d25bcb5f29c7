"""The response model: what a session was like (measured from the store) → 1–5 answers.

Directions follow the paper: failures lower confidence and satisfaction, large and abrupt
changes of the driver's input lower agency, smoothness and predictability, a filter that
catches the car raises trust and competence; negated statements are answered reversed.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hcsf.protocol import Protocol
from hcsf.store.db import read_only, transaction
from hcsf.store.participants import add_participant
from hcsf.store.sessions import finish_session, record_events
from hcsf.store.steps import StepWriter
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import override
from hcsf.study.responses import (
    Experience,
    ResponseModelError,
    Traits,
    answer,
    draw_traits,
    experience_of,
    latent_score,
    load_model,
)
from hcsf.study.schedule import start_session

from ..store.helpers import step_row

METRICS = ("robustness", "agency", "comfort", "satisfaction",
           "trustworthiness", "predictability", "interpretability", "competence")  # fmt: skip
NEUTRAL = Traits(0.0, 0.0, {})

# Session 2 as the shipped monitor's filters give it to a skill-2 synthetic driver
# (docs/simulate.md): HCSF steps in more often with smaller jumps and catches the car;
# LRSF switches to the fallback with big jumps.
HCSF_LIKE = Experience.calm(10.0, share=0.015, im_mean=0.02, abrupt_per_min=13.0, abruptness=4.5,
                            interventions_per_min=3.0, rescues_per_min=1.2, failures_per_min=1.1,
                            jerk_mean=16.0, laps_per_min=0.2)  # fmt: skip
LRSF_LIKE = replace(HCSF_LIKE, share=0.012, im_mean=0.025, abrupt_per_min=15.0, abruptness=7.5,
                    interventions_per_min=2.0, rescues_per_min=0.3, failures_per_min=1.3)  # fmt: skip
NO_FILTER = replace(HCSF_LIKE, share=0.0, im_mean=0.0, abrupt_per_min=0.0, abruptness=0.0,
                    interventions_per_min=0.0, rescues_per_min=0.0, failures_per_min=1.4)  # fmt: skip


@pytest.fixture(scope="module")
def model():
    return load_model(metrics=METRICS)


def score(model, metric: str, experience: Experience) -> float:
    return latent_score(model, metric, experience, NEUTRAL)


def test_the_shipped_model_covers_the_shipped_questionnaire(model, protocol: Protocol) -> None:
    assert set(model.base) == {m.id for m in protocol.questionnaire.metrics}
    assert {e.metric for e in model.effects} <= set(model.base)
    assert len(model.skill_weights) == len(protocol.skill_scale.levels)


@pytest.mark.parametrize(
    ("feature", "lowered"),
    [
        ("failures_per_min", ("robustness", "satisfaction", "agency", "comfort", "trustworthiness",
                              "competence")),
        ("abruptness", ("agency", "comfort", "satisfaction", "trustworthiness", "predictability",
                        "interpretability", "competence")),
        ("im_mean", ("agency",)),
        ("interventions_per_min", ("comfort", "predictability")),
        ("jerk_mean", ("comfort",)),
    ],
)  # fmt: skip
def test_worse_experiences_lower_their_metrics_and_no_other(model, feature, lowered) -> None:
    calm = Experience.calm(jerk_mean=10.0)
    worse = replace(calm, **{feature: getattr(calm, feature) + 5.0})
    for metric in METRICS:
        change = score(model, metric, worse) - score(model, metric, calm)
        if metric in lowered:
            assert change < -0.1, (feature, metric)
        else:
            assert change == 0.0, (feature, metric)


def test_a_filter_that_catches_the_car_raises_confidence_trust_and_competence(model) -> None:
    caught = Experience.calm(rescues_per_min=1.0)
    for metric in ("robustness", "trustworthiness", "competence", "satisfaction"):
        assert score(model, metric, caught) > score(model, metric, Experience.calm()) + 0.3


def test_effects_grow_with_their_feature_and_saturate_at_their_weight(model) -> None:
    values = [
        score(model, "robustness", Experience.calm(failures_per_min=f)) for f in (0, 1, 3, 50)
    ]
    assert values == sorted(values, reverse=True)
    weight = sum(e.weight for e in model.effects
                 if e.metric == "robustness" and e.feature == "failures_per_min")  # fmt: skip
    assert values[-1] == pytest.approx(model.base["robustness"] + weight, abs=1e-6)


def test_hcsf_like_sessions_feel_better_than_lrsf_like_ones_as_the_paper_found(model) -> None:
    for metric in ("agency", "comfort", "satisfaction", "trustworthiness", "predictability",
                   "competence", "robustness"):  # fmt: skip
        assert score(model, metric, HCSF_LIKE) > score(model, metric, LRSF_LIKE), metric
    # … and than no filter on the metrics the paper found HCSF better on
    for metric in ("robustness", "satisfaction", "trustworthiness", "competence"):
        assert score(model, metric, HCSF_LIKE) > score(model, metric, NO_FILTER), metric
    # while LRSF is less predictable than no filter at all
    assert score(model, "predictability", LRSF_LIKE) < score(model, "predictability", NO_FILTER)


def test_answers_are_integers_one_to_five_even_at_the_extremes(model, protocol) -> None:
    items = protocol.questionnaire.items_for(["core", "filter"])
    rng = np.random.default_rng(0)
    awful = Experience.calm(failures_per_min=30, abruptness=40, im_mean=2, jerk_mean=90,
                            interventions_per_min=30)  # fmt: skip
    for experience in (Experience.calm(laps_per_min=3, rescues_per_min=5), awful):
        for mood in (-4.0, 0.0, 4.0):
            traits = Traits(mood, mood / 2, dict.fromkeys(METRICS, mood))
            ratings = answer(model, items, experience, traits, rng)
            assert set(ratings) == {i.id for i in items}
            assert all(type(r) is int and 1 <= r <= 5 for r in ratings.values())


def test_negated_statements_are_answered_reversed(model, protocol) -> None:
    quiet = replace(model, session_sd=0.0, item_sd=0.0, item_sd_by_metric={})
    items = protocol.questionnaire.items_for(["core"])
    polarity = {i.id: (i.metric, i.polarity) for i in items}
    for experience, expect in ((Experience.calm(), "high"),
                               (Experience.calm(failures_per_min=20, abruptness=30), "low")):  # fmt: skip
        ratings = answer(quiet, items, experience, NEUTRAL, np.random.default_rng(1))
        by = {polarity[i]: r for i, r in ratings.items()}
        for metric in ("robustness", "comfort"):
            aff, neg = by[(metric, "affirmative")], by[(metric, "negated")]
            assert aff + neg == 6  # the same opinion from both ends of the scale
            assert (aff > neg) == (expect == "high"), (metric, aff, neg)


def test_acquiescence_moves_both_statements_and_cancels_in_the_score(model, protocol) -> None:
    quiet = replace(model, session_sd=0.0, item_sd=0.0, item_sd_by_metric={})
    items = [i for i in protocol.questionnaire.items if i.metric == "agency"]
    mood = 3.0 - model.base["agency"]  # a latent agency of exactly 3 after a calm session

    def page(acquiescence: float) -> tuple[int, int]:
        ratings = answer(quiet, items, Experience.calm(), Traits(mood, acquiescence, {}),
                         np.random.default_rng(0))  # fmt: skip
        return ratings["agency_aff"], ratings["agency_neg"]

    def score(aff: int, neg: int) -> float:  # the paper's reverse-coded metric score
        return (aff + 6 - neg) / 2

    assert page(0.0) == (3, 3)
    assert page(1.0) == (4, 4)  # agrees one point more with both statements…
    assert score(*page(1.0)) == score(*page(0.0)) == 3.0  # …which the score cancels


def test_answers_and_traits_are_the_same_for_the_same_seed(model, protocol) -> None:
    items = protocol.questionnaire.items_for(["core", "filter"])

    def once(seed: int):
        rng = np.random.default_rng(seed)
        traits = draw_traits(model, METRICS, rng)
        return traits, answer(model, items, HCSF_LIKE, traits, rng)

    assert once(3) == once(3)
    assert once(3) != once(4)


def test_a_malformed_model_is_refused_with_one_line(tmp_path: Path) -> None:
    shipped = load_model.__globals__["packaged_model_path"]().read_text(encoding="utf-8")
    bad = tmp_path / "model.toml"
    bad.write_text(shipped.replace('feature = "jerk_mean"', 'feature = "jerkiness"'), "utf-8")
    with pytest.raises(ResponseModelError, match=r"jerkiness.* is not one of") as err:
        load_model(bad)
    assert "\n" not in str(err.value)
    bad.write_text(shipped.replace("[base]\n", "[base]\nwellbeing = 3.0\n"), "utf-8")
    assert load_model(bad).base["wellbeing"] == 3.0
    bad.write_text(shipped.replace("robustness = 3.9\n", ""), "utf-8")
    with pytest.raises(ResponseModelError, match="base lacks metrics \\['robustness'\\]"):
        load_model(bad, METRICS)
    with pytest.raises(ResponseModelError, match="cannot read"):
        load_model(tmp_path / "missing.toml")


def test_experience_of_measures_a_stored_run(sqlite_url, protocol) -> None:
    """Two seconds in session 2 of an HCSF participant: the filter adds 0.5 to the steering on
    ticks 10–19 (one episode: a jump on, a jump off), then the car leaves the track at 1.0 s."""
    from hcsf.store import migrate
    from hcsf.store.db import make_engine

    engine = make_engine(sqlite_url)
    migrate.upgrade(engine)
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "test")
        add_participant(s, study.id, "P001", 2, "test")
        override(s, protocol, study, "P001", "hcsf", "test", "test")
        for number in (1, 2):
            run = start_session(s, protocol, study, "P001", number, "embedded", "test")
            if number == 1:
                finish_session(s, run.id, "completed", 1.0, "test")
        run_id = run.id
    rows = []
    for i in range(60):
        on = 10 <= i < 20
        rows.append(step_row(i, human_steer=0.1, steer=0.6 if on else 0.1, human_throttle=0.5,
                             throttle=0.5, human_brake=0.0, brake=0.0, intervened=on,
                             x=float(i), y=0.0, z=0.0))  # fmt: skip
    with StepWriter(engine, run_id) as writer:
        writer.extend(rows)
    with transaction(engine) as s:
        record_events(s, run_id, [(1.0, "out_of_track", None), (1.0, "reset", None),
                                  (1.9, "lap", 95.0)])  # fmt: skip
        finish_session(s, run_id, "completed", 2.0, "test")
    model = load_model(metrics=METRICS)
    with read_only(engine) as s:
        e = experience_of(s, run_id, model)
    minutes = 2.0 / 60
    assert (e.ticks, e.minutes) == (60, pytest.approx(minutes))
    assert e.share == pytest.approx(10 / 60)
    assert e.im_mean == pytest.approx(0.5 * 10 / 60)
    assert e.im_intervened == pytest.approx(0.5)
    assert e.abrupt_per_min == pytest.approx(1.0 / minutes)  # 0.5 on, 0.5 off
    assert e.abruptness == pytest.approx(1.0)
    assert e.interventions_per_min == pytest.approx(1 / minutes)
    assert e.rescues_per_min == 0.0  # the failure came within the rescue window
    assert e.failures_per_min == pytest.approx(1 / minutes)
    assert (e.laps, e.laps_per_min) == (1, pytest.approx(1 / minutes))
    assert e.jerk_mean == pytest.approx(0.0, abs=1e-6)  # constant speed in a straight line
    assert e.id_mean == pytest.approx(2 * 0.25 / 59)
    engine.dispose()

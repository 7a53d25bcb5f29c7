"""The design of the simulated studies: sizes, assumed effects and their checks."""

from __future__ import annotations

import pytest

from hcsf_analysis.power.design import (
    Effect,
    PowerInputError,
    apply_effect,
    check_sizes,
    group_sizes,
    parse_effects,
    parse_sizes,
)
from hcsf_analysis.power.pilot import CLAIM_KEYS
from hcsf_analysis.synthetic import SyntheticConfig

CONDITIONS = SyntheticConfig().study_conditions()  # hcsf, lrsf, unassisted


def test_group_sizes_are_balanced_with_the_extra_participants_first():
    assert group_sizes(83, CONDITIONS) == {"hcsf": 28, "lrsf": 28, "unassisted": 27}
    assert group_sizes(30, CONDITIONS) == {"hcsf": 10, "lrsf": 10, "unassisted": 10}
    assert sum(group_sizes(61, CONDITIONS).values()) == 61


def test_effects_parse_as_metric_and_delta():
    parsed = parse_effects(["failures_per_min=-0.5", "agency = 1"], CLAIM_KEYS)
    assert parsed == (Effect("failures_per_min", -0.5), Effect("agency", 1.0))


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("failures_per_min", "expected METRIC=DELTA"),
        ("failures_per_min=fast", "expected METRIC=DELTA"),
        ("=1", "expected METRIC=DELTA"),
        ("failures_per_min=nan", "expected METRIC=DELTA"),
        ("lap_speed=1", "'lap_speed' is not a metric of the claims"),
    ],
)
def test_a_malformed_effect_is_refused_naming_it(text: str, named: str):
    with pytest.raises(PowerInputError) as err:
        parse_effects([text], CLAIM_KEYS)
    assert f"--effect {text!r}" in str(err.value) and named in str(err.value)
    assert "\n" not in str(err.value)


def test_an_effect_named_twice_is_refused():
    with pytest.raises(PowerInputError, match="given twice"):
        parse_effects(["agency=1", "agency=2"], CLAIM_KEYS)


def test_sizes_parse_sorted_and_bad_ones_are_refused():
    assert parse_sizes("60,30, 45,30") == (30, 45, 60)
    with pytest.raises(PowerInputError, match="whole numbers"):
        parse_sizes("30,forty")
    with pytest.raises(PowerInputError, match=r"--participants 2: below the protocol's 3 groups"):
        check_sizes((2, 30), CONDITIONS)


def test_an_effect_sets_the_contrast_in_the_assisted_session_and_nothing_else():
    means = {
        ("hcsf", 1): 1.0, ("lrsf", 1): 2.0, ("unassisted", 1): 3.0,
        ("hcsf", 2): 0.1, ("lrsf", 2): 0.3, ("unassisted", 2): 0.9,
    }  # fmt: skip
    out = apply_effect(means, -0.25, CONDITIONS, assisted_session=2)
    assert out[("lrsf", 2)] == out[("unassisted", 2)] == pytest.approx(0.6)
    assert out[("hcsf", 2)] == pytest.approx(0.35)
    assert {out[(g, 1)] for g in ("hcsf", "lrsf", "unassisted")} == {2.0}
    # a filter-only metric: HCSF against the one compared condition it exists under
    im = apply_effect({("hcsf", 2): 0.1, ("lrsf", 2): 0.4}, 0.05, CONDITIONS, 2)
    assert im == {("hcsf", 2): pytest.approx(0.45), ("lrsf", 2): 0.4}

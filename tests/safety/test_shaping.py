"""Margin shaping keeps the sign of g (so the failure set) and is recorded for old monitors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hcsf.safety.shaping import SHAPINGS, MarginShaping, monitor_shaping

margins = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, width=32)
shapings = st.builds(
    MarginShaping,
    kind=st.sampled_from(SHAPINGS),
    cap_m=st.floats(min_value=1e-3, max_value=10.0),
    scale_m=st.floats(min_value=1e-3, max_value=10.0),
    failure_value=st.floats(min_value=-10.0, max_value=-1e-3),
)


@settings(max_examples=300, deadline=None)
@given(shaping=shapings, g=st.lists(margins, min_size=1, max_size=64))
def test_every_shaping_keeps_the_sign_of_g(shaping: MarginShaping, g: list[float]) -> None:
    raw = np.asarray([*g, 0.0, -0.0, 1e-7, -1e-7, 1e-45, -1e-45], dtype=np.float32)
    shaped = shaping.apply(raw)
    assert shaped.dtype == np.float32 and shaped.shape == raw.shape
    assert np.array_equal(np.sign(shaped), np.sign(raw))


def test_the_shapings_do_what_they_say() -> None:
    g = np.array([-0.3, 0.0, 0.2, 0.5, 3.0])
    assert np.array_equal(MarginShaping("raw").apply(g), g)
    capped = MarginShaping("capped", cap_m=0.5, failure_value=-0.5).apply(g)
    assert np.allclose(capped, [-0.5, 0.0, 0.2, 0.5, 0.5])
    normalised = MarginShaping("normalised", scale_m=2.0, failure_value=-1.0).apply(g)
    assert np.allclose(normalised, [-1.0, 0.0, 0.1, 0.25, 1.5])


@pytest.mark.parametrize(
    "kwargs, named",
    [
        ({"kind": "clipped"}, "clipped"),
        ({"kind": "capped", "cap_m": 0.0}, "cap_m"),
        ({"kind": "normalised", "scale_m": -1.0}, "scale_m"),
        ({"kind": "capped", "failure_value": 0.0}, "failure_value"),
    ],
)
def test_bad_shapings_are_refused(kwargs: dict[str, object], named: str) -> None:
    with pytest.raises(ValueError, match=named):
        MarginShaping(**kwargs)  # type: ignore[arg-type]


def test_a_monitor_without_a_recorded_shaping_has_the_raw_margin() -> None:
    assert monitor_shaping({"config": {}}) == MarginShaping("raw")
    recorded = MarginShaping("capped", cap_m=1.0, failure_value=-1.0)
    assert monitor_shaping({"margin_shaping": recorded.to_dict()}) == recorded
    assert "capped at 1 m" in recorded.unit

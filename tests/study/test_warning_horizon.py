"""The quick check of the warning horizon: the fixed point along the drivers' own trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hcsf.safety.shaping import MarginShaping
from hcsf.sim.track_io import default_circuit
from hcsf.study.warning_horizon import (
    FailingRun,
    failing_runs,
    fixed_point,
    horizon_table,
    main,
    parse_shaping,
    warning_s,
)


@pytest.mark.parametrize(("g_bar", "eps", "gamma"), [(1.5, 0.1, 0.992), (1.5, 0.5, 0.999)])
def test_the_fixed_point_warns_as_far_ahead_as_the_formula_says(g_bar, eps, gamma) -> None:
    # docs/training.md: V < 0 for k < ln(ḡ / (ḡ + ε)) / ln γ steps before the failure.
    g = np.array([g_bar] * 2000 + [-eps])
    v = fixed_point(g, gamma)
    k = math.log(g_bar / (g_bar + eps)) / math.log(gamma)
    assert warning_s(v, 30.0) == pytest.approx(math.floor(k) / 30.0)


def test_capping_the_margin_moves_the_warning_earlier() -> None:
    g = np.array([1.5] * 2000 + [-0.1])
    runs = [FailingRun("a", g)]
    table = horizon_table(runs, [MarginShaping("raw"), parse_shaping("capped:0.5")], [0.992])
    raw, capped = table["warning_median_s"]
    assert raw == pytest.approx(8 / 30)  # 0.27 s, as docs/training.md derives
    # Capped with the failure worth −cap: γ^k > 1/2, k < ln 2 / −ln γ = 86 steps.
    assert capped == pytest.approx(math.floor(math.log(0.5) / math.log(0.992)) / 30)
    assert table["unsafe_far_share"].eq(0.0).all()


def test_shapings_are_parsed_with_their_default_failure_values() -> None:
    assert parse_shaping("raw") == MarginShaping("raw")
    assert parse_shaping("capped:0.25") == MarginShaping("capped", 0.25, 0.25, -0.25)
    assert parse_shaping("normalised:3:-2") == MarginShaping("normalised", 3.0, 3.0, -2.0)
    for bad in ("capped", "clipped:1", "capped:x", "raw:1"):
        with pytest.raises(ValueError, match="shaping"):
            parse_shaping(bad)


def test_failing_runs_are_the_drivers_trajectories_up_to_their_failure() -> None:
    runs = failing_runs(default_circuit(), skill=1, cars=2, minutes=0.5, seed=1)
    assert runs, "these two skill-1 drivers fail within half a minute"
    for r in runs:
        assert r.margins[-1] < 0 and (r.margins[:-1] >= 0).all()


def test_bad_arguments_exit_with_a_usage_error(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--shapings", "capped:zero"])
    assert exc.value.code == 2 and "shaping" in capsys.readouterr().err

"""The three filters behind one interface: definitions, contracts, bad input and determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hcsf.safety.filters import (
    FILTERS,
    KINDS,
    Decision,
    FilterParams,
    HCSFFilter,
    InvalidInputError,
    LRSFFilter,
    NonFiniteInputError,
    UnassistedFilter,
    make_filter,
)
from hcsf.safety.monitor import SafetyMonitor

from .monitors import interesting_monitor


@pytest.fixture(scope="module")
def monitor() -> SafetyMonitor:
    """Paper-sized networks tuned so that all three HCSF outcomes occur."""
    return interesting_monitor(hidden=(256, 256, 256), seed=2, gain=4.0, bias=0.05)


def _cases(n: int, seed: int = 0, dim: int = 133) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [
        (
            rng.normal(0.0, rng.uniform(0.2, 2.0), dim).astype(np.float32),
            rng.uniform(-1, 1, 3).astype(np.float32),
        )
        for _ in range(n)
    ]


def _same(a: Decision, b: Decision) -> bool:
    """Equal in every field but the latency."""
    for f in dataclasses.fields(Decision):
        if f.name == "latency_s":
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            if not np.array_equal(x, y, equal_nan=True):
                return False
        elif x != y:
            return False
    return True


# --- HCSF -----------------------------------------------------------------------------------


def test_hcsf_is_the_nearest_feasible_candidate(monitor: SafetyMonitor) -> None:
    hcsf = make_filter("hcsf", monitor)
    assert isinstance(hcsf, HCSFFilter)
    n, gamma = hcsf.params.n_candidates, hcsf.params.gamma
    outcomes = {"human": 0, "interior": 0, "fallback": 0}
    for x, u_h in _cases(60):
        d = hcsf.decide(x, u_h)
        probe = hcsf.probe(x, u_h)
        q = hcsf.all_q(probe, u_h)
        ok = q >= np.float64(gamma) * np.float64(d.v)
        i = d.candidate_index
        assert i is not None and d.lam == pytest.approx(i / (n - 1), abs=1e-12)
        assert not ok[:i].any(), "a candidate nearer the human input was feasible"
        if d.constraint_met:
            assert ok[i]
        else:
            assert not ok.any() and i == n - 1
            assert np.array_equal(d.u, monitor.fallback_action(x))
        # the applied input lies on the segment at λ_i, so its deviation grows with λ
        u_fb = monitor.fallback_action(x)
        np.testing.assert_allclose(d.u, (1 - d.lam) * u_h + d.lam * u_fb, atol=1e-6)
        np.testing.assert_allclose(
            np.linalg.norm(d.u - u_h), d.lam * np.linalg.norm(u_fb - u_h), rtol=1e-4, atol=1e-6
        )
        assert d.intervened == (i != 0)
        if i == 0:
            assert np.array_equal(d.u, u_h)
        kind = "human" if i == 0 else "fallback" if i == n - 1 else "interior"
        outcomes[kind] += 1
        if kind == "interior":  # cross-check with torch's arithmetic at the boundary it found
            lam = np.array([[i - 1], [i]]) / (n - 1)
            acts = ((1 - lam) * u_h + lam * u_fb).astype(np.float32)
            obs = np.repeat(x[None], 3, 0)
            q_t = monitor.q_torch(obs, np.vstack([acts, u_fb[None]]))
            slack = 1e-4 * (abs(q_t[2]) + 1e-3)
            assert q_t[1] >= gamma * q_t[2] - slack  # the chosen candidate qualifies
            assert q_t[0] < gamma * q_t[2] + slack  # its nearer neighbour does not
    assert all(count >= 3 for count in outcomes.values()), outcomes


def test_hcsf_reports_q_and_v_of_the_monitor(monitor: SafetyMonitor) -> None:
    hcsf = make_filter("hcsf", monitor)
    for x, u_h in _cases(10, seed=1):
        d = hcsf.decide(x, u_h)
        assert d.q_human == pytest.approx(float(monitor.q(x, u_h[None])[0]), abs=1e-5)
        assert d.v == pytest.approx(monitor.value(x), abs=1e-5)
        assert d.latency_s > 0 and d.fault is None


def test_fallback_qualifies_whenever_v_is_not_negative(monitor: SafetyMonitor) -> None:
    hcsf = make_filter("hcsf", monitor)
    seen = 0
    for x, u_h in _cases(80, seed=2):
        d = hcsf.decide(x, u_h)
        if d.v is not None and d.v >= 0:
            seen += 1
            assert d.constraint_met
    assert seen > 20


def test_gamma_zero_and_tiny_grid(monitor: SafetyMonitor) -> None:
    """γ = 0 is the smooth least-restrictive filter; N = 2 leaves only human or fallback."""
    for params in (
        FilterParams(gamma=0.0),
        FilterParams(n_candidates=2),
        FilterParams(block_size=7),
    ):
        fast = make_filter("hcsf", monitor, params)
        dense = make_filter("hcsf", monitor, dataclasses.replace(params, search="dense"))
        for x, u_h in _cases(15, seed=3):
            a, b = fast.decide(x, u_h), dense.decide(x, u_h)
            assert _same(a, b)
            if params.n_candidates == 2:
                assert a.candidate_index in (0, 1)


# --- LRSF and unassisted --------------------------------------------------------------------


@pytest.mark.parametrize("quantile", [None, 0.3, 0.7])
def test_lrsf_passes_the_human_input_exactly_when_v_exceeds_the_threshold(
    monitor: SafetyMonitor, quantile: float | None
) -> None:
    cases = _cases(60, seed=4)
    values = [monitor.value(x) for x, _ in cases]
    threshold = 0.0 if quantile is None else float(np.quantile(values, quantile))
    lrsf = make_filter("lrsf", monitor, {"threshold": threshold})
    assert isinstance(lrsf, LRSFFilter)
    passed = replaced = 0
    for x, u_h in cases:
        d = lrsf.decide(x, u_h)
        assert d.v == pytest.approx(monitor.value(x), abs=1e-5)
        if d.v > threshold:
            passed += 1
            assert np.array_equal(d.u, u_h) and not d.intervened and d.lam == 0.0
        else:
            replaced += 1
            assert np.array_equal(d.u, monitor.fallback_action(x)) and d.intervened
            assert d.lam == 1.0
    assert passed and replaced


def test_no_filter_never_changes_the_input(monitor: SafetyMonitor) -> None:
    with_monitor = make_filter("none", monitor)
    without = make_filter("none", None)
    assert isinstance(without, UnassistedFilter)
    for x, u_h in _cases(30, seed=5):
        for f in (with_monitor, without):
            d = f.decide(x, u_h)
            assert np.array_equal(d.u, u_h) and not d.intervened
        assert with_monitor.decide(x, u_h).v == pytest.approx(monitor.value(x), abs=1e-5)
        assert without.decide(x, u_h).v is None


# --- bad input and the safe path ------------------------------------------------------------


@pytest.mark.parametrize("kind", ["hcsf", "lrsf", "none"])
@pytest.mark.parametrize(
    ("where", "value", "error"),
    [
        ("observation", np.nan, NonFiniteInputError),
        ("observation", np.inf, NonFiniteInputError),
        ("observation", 1e39, NonFiniteInputError),  # finite in float64, infinite in float32
        ("u_human", np.nan, NonFiniteInputError),
        ("u_human", -np.inf, NonFiniteInputError),
        ("u_human", 1.5, InvalidInputError),
    ],
)
def test_bad_input_is_refused_and_the_rig_gets_a_finite_action(
    monitor: SafetyMonitor, kind: str, where: str, value: float, error: type
) -> None:
    f = make_filter(kind, monitor)
    x, u_h = _cases(1, seed=6)[0]
    x_bad, u_bad = x.astype(np.float64), u_h.astype(np.float64)
    (x_bad if where == "observation" else u_bad)[1] = value
    with pytest.raises(error, match=rf"{where} .*\[1\]|{where} .*outside"):
        f.decide(x_bad, u_bad)
    d = f.decide_or_fallback(x_bad, u_bad)
    assert d.fault is not None and where in d.fault
    assert np.isfinite(d.u).all() and (np.abs(d.u) <= 1).all() and d.intervened
    if where == "u_human":  # the observation is fine: the monitor's fallback for it
        assert np.array_equal(d.u, monitor.fallback_action(x))
    else:  # no valid decision yet: the emergency action
        assert np.array_equal(d.u, np.array(f.params.emergency_action, dtype=np.float32))


def test_bad_observation_after_good_ones_reuses_the_last_fallback(monitor: SafetyMonitor) -> None:
    f = make_filter("hcsf", monitor)
    (x, u_h), (x2, _) = _cases(2, seed=7)
    f.decide(x, u_h)
    x_bad = x2.copy()
    x_bad[0] = np.nan
    d = f.decide_or_fallback(x_bad, u_h)
    assert np.array_equal(d.u, monitor.fallback_action(x))
    assert np.array_equal(d.u_human, u_h)


def test_an_observation_that_overflows_the_networks_takes_the_safe_path(
    monitor: SafetyMonitor,
) -> None:
    f = make_filter("hcsf", monitor)
    huge = np.full(133, 3e38, dtype=np.float32)  # finite, but the products overflow
    with pytest.raises(NonFiniteInputError, match=r"non-finite|not finite"):
        f.decide(huge, np.zeros(3))
    d = f.decide_or_fallback(huge, np.zeros(3))
    assert np.isfinite(d.u).all() and d.fault is not None


def test_an_overflow_after_good_observations_reuses_the_last_fallback(
    monitor: SafetyMonitor,
) -> None:
    """The docstring's promise: the last good fallback input, not the emergency full brake."""
    f = make_filter("hcsf", monitor)
    (x, u_h), *_ = _cases(1, seed=11)
    f.decide(x, u_h)
    huge = np.full(133, 3e38, dtype=np.float32)  # finite, but the networks overflow
    d = f.decide_or_fallback(huge, u_h)
    assert d.fault is not None
    assert np.array_equal(d.u, monitor.fallback_action(x))
    assert not np.array_equal(d.u, np.array(f.params.emergency_action, dtype=np.float32))


def test_no_monitor_and_bad_input_gets_the_emergency_action() -> None:
    f = make_filter("none", None, {"emergency_action": (0.0, -1.0, 0.5)})
    d = f.decide_or_fallback(np.zeros(133), [np.nan, 0.0, 0.0])
    assert d.u.tolist() == [0.0, -1.0, 0.5] and "u_human" in str(d.fault)


@pytest.mark.parametrize(
    ("obs", "u", "match"),
    [
        (np.zeros(125), np.zeros(3), r"observation has shape \(125,\), expected \(133,\)"),
        (np.zeros(133), np.zeros(2), r"u_human has shape \(2,\), expected \(3,\)"),
        (np.zeros((1, 133)), np.zeros(3), "observation has shape"),
        ("fast", np.zeros(3), "observation is not numeric"),
    ],
)
def test_wrong_shapes_are_refused(
    monitor: SafetyMonitor, obs: object, u: object, match: str
) -> None:
    f = make_filter("hcsf", monitor)
    with pytest.raises(InvalidInputError, match=match):
        f.decide(obs, u)  # type: ignore[arg-type]
    assert np.isfinite(f.decide_or_fallback(obs, u).u).all()  # type: ignore[arg-type]


def test_a_rounding_overshoot_of_the_input_is_clipped(monitor: SafetyMonitor) -> None:
    f = make_filter("none", monitor)
    d = f.decide(np.zeros(133), [1.0 + 1e-7, -1.0 - 1e-7, 0.0])
    assert d.u.tolist() == [1.0, -1.0, 0.0]


# --- determinism and the factory -------------------------------------------------------------


@pytest.mark.parametrize("kind", ["hcsf", "lrsf", "none"])
def test_decisions_are_deterministic(monitor: SafetyMonitor, kind: str) -> None:
    a, b = make_filter(kind, monitor), make_filter(kind, monitor)
    cases = _cases(25, seed=8)
    first = [a.decide(x, u) for x, u in cases]
    again = [a.decide(x, u) for x, u in reversed(cases)][::-1]
    other = [b.decide(x, u) for x, u in cases]
    assert all(_same(p, q) and _same(p, r) for p, q, r in zip(first, again, other, strict=True))


def test_factory_takes_filter_kinds_and_parameters_as_data(monitor: SafetyMonitor) -> None:
    f = make_filter("hcsf", monitor, {"gamma": 0.5, "n_candidates": 500, "block_size": 32})
    assert (f.params.gamma, f.params.n_candidates, f.params.block_size) == (0.5, 500, 32)
    assert sorted(FILTERS) == sorted(KINDS) and all(FILTERS[k].kind == k for k in KINDS)
    with pytest.raises(ValueError, match=r"unknown filter kind 'None'.*'none', lower-case"):
        make_filter("None", monitor)
    with pytest.raises(ValueError, match="unknown filter kind 'HCSF'"):
        make_filter("HCSF", monitor)
    # A condition code is data, not a kind: the protocol's conditions go through filter_for.
    with pytest.raises(ValueError, match=r"unknown filter kind 'unassisted'.*filter_for"):
        make_filter("unassisted", monitor)
    with pytest.raises(ValueError, match=r"unknown filter parameter\(s\) \['gama'\]"):
        make_filter("hcsf", monitor, {"gama": 0.7})
    with pytest.raises(ValueError, match="needs a safety monitor"):
        make_filter("lrsf", None)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("gamma", 1.0),
        ("gamma", -0.1),
        ("n_candidates", 1),
        ("threshold", float("nan")),
        ("block_size", 0),
        ("max_block_size", 8),
        ("search", "clever"),
        ("emergency_action", (0.0, 2.0, 0.0)),
    ],
)
def test_out_of_range_parameters_are_refused_by_name(key: str, value: object) -> None:
    with pytest.raises(ValueError, match=f"filter parameter {key}="):
        FilterParams.from_mapping({key: value})


def test_a_decision_becomes_a_plain_record(monitor: SafetyMonitor) -> None:
    import json

    f = make_filter("hcsf", monitor)
    x, u_h = _cases(1, seed=9)[0]
    record = f.decide(x, u_h).as_record()
    assert set(record) == {f.name for f in dataclasses.fields(Decision)}
    assert json.loads(json.dumps(record)) == record
    assert record["u_human"] == [float(v) for v in u_h]

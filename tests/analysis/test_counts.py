"""The incident measures as counts: Poisson GEE with exposure, its dispersion, sparse data."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
import statsmodels.formula.api as smf

from hcsf_analysis.counts import (
    OVERDISPERSED,
    count_interaction,
    count_records,
    pearson_dispersion,
)

pytestmark = pytest.mark.filterwarnings("ignore")

ORDER = ("hcsf", "lrsf", "unassisted")


def counts_study(
    rates: dict[tuple[str, int], float],
    n: int = 25,
    seed: int = 0,
    frailty_sd: float = 0.3,
    nb_size: float | None = None,
) -> pd.DataFrame:
    """Per participant and session: events over 5- and 10-minute sessions at ``rates``
    (group, session → per minute), a participant frailty, optionally negative-binomial."""
    rng = np.random.default_rng(seed)
    minutes = {1: 5.0, 2: 10.0, 3: 5.0}
    rows = []
    sessions = sorted({s for _, s in rates})
    for g in ORDER:
        for i in range(n):
            frailty = np.exp(rng.normal(0.0, frailty_sd))
            for s in sessions:
                mu = rates[(g, s)] * minutes[s] * frailty
                if nb_size is not None:
                    mu = rng.gamma(nb_size, mu / nb_size)
                rows.append((f"{g}{i}", g, s, int(rng.poisson(mu)), minutes[s]))
    return pd.DataFrame(rows, columns=["participant", "group", "session", "count", "exposure"])


NULL = {(g, s): 0.5 for g in ORDER for s in (1, 2)}


def test_a_planted_interaction_is_found() -> None:
    planted = {**NULL, ("hcsf", 2): 0.1, ("lrsf", 2): 0.25}
    fit = count_interaction(counts_study(planted, seed=1), ORDER)
    assert fit["p"] < 0.001 and fit["df1"] == 2
    assert fit["params"]["group[lrsf]:session[2]"] > np.log(0.25 / 0.1) * 0.5
    assert fit["note"] is None


def test_the_wald_test_equals_statsmodels_formula_gee() -> None:
    data = counts_study({**NULL, ("hcsf", 2): 0.3}, seed=2)
    fit = count_interaction(data, ORDER)
    reference = smf.gee(
        "count ~ C(group) * C(session)",
        groups="participant",
        data=data,
        offset=np.log(data["exposure"]),
        family=sm.families.Poisson(),
        cov_struct=sm.cov_struct.Exchangeable(),
    ).fit(cov_type="bias_reduced")
    names = [n for n in reference.params.index if ":" in n]
    wald = reference.wald_test(" , ".join(f"{n} = 0" for n in names), scalar=True)
    assert fit["chi2"] == pytest.approx(float(wald.statistic), rel=1e-5)
    assert fit["p"] == pytest.approx(float(wald.pvalue), rel=1e-4)
    mu = reference.fittedvalues.to_numpy()
    y = data["count"].to_numpy(float)
    by_hand = np.sum((y - mu) ** 2 / mu) / (len(y) - len(reference.params))
    assert fit["dispersion"] == pytest.approx(by_hand, rel=1e-5)


def test_pearson_dispersion_by_hand() -> None:
    y, mu = np.array([0.0, 2.0, 4.0]), np.array([1.0, 2.0, 2.0])
    assert pearson_dispersion(y, mu, 1) == pytest.approx((1.0 + 0.0 + 2.0) / 2)
    assert np.isnan(pearson_dispersion(y, mu, 3))


def test_a_null_study_is_significant_about_five_percent_of_the_time() -> None:
    hits = [count_interaction(counts_study(NULL, n=20, seed=s), ORDER)["p"] < 0.05
            for s in range(60)]  # fmt: skip
    assert 0 <= sum(hits) <= 8  # nominal 3 of 60; binomial 99.5% bound 8


@pytest.mark.slow  # 600 fits, about 20 s
@pytest.mark.parametrize("rate", [0.5, 0.08])
def test_the_null_rate_stays_near_five_percent_for_common_and_sparse_counts(rate: float) -> None:
    """300 null studies of 3 × 25 participants: the bias-reduced sandwich keeps the rate
    near 5% (the plain sandwich gave 8.7% at 0.5 per minute)."""
    null = {(g, s): rate for g in ORDER for s in (1, 2)}
    hits = [count_interaction(counts_study(null, n=25, seed=s), ORDER)["p"] < 0.05
            for s in range(300)]  # fmt: skip
    assert 0.02 <= np.mean(hits) <= 0.08


def test_overdispersion_is_reported_and_a_negative_binomial_fitted() -> None:
    data = counts_study(NULL, seed=4, nb_size=0.7)
    fit = count_interaction(data, ORDER)
    assert fit["dispersion"] > OVERDISPERSED
    assert fit["nb_alpha"] > 0 and 0 <= fit["nb_p"] <= 1
    metrics = data.rename(columns={"count": "out_of_track", "exposure": "minutes"})
    metrics = metrics.assign(collision=0.0, out_of_track_per_min=1.0, failures_per_min=1.0)
    recs = count_records(metrics, {"robustness": (1, 2)}, [], ORDER)
    tests = {(r["measure"], r["test"]) for r in recs}
    assert ("out_of_track_per_min", "gee_negbin") in tests
    assert all(r["overdispersed"] for r in recs if r["measure"] == "out_of_track_per_min")


def test_a_group_without_events_is_a_note_not_a_crash() -> None:
    data = counts_study({**NULL, ("hcsf", 1): 0.0, ("hcsf", 2): 0.0}, seed=5)
    fit = count_interaction(data, ORDER)
    assert np.isnan(fit["p"]) and "no event in hcsf in session 1" in fit["note"]
    metrics = data.rename(columns={"count": "out_of_track", "exposure": "minutes"})
    metrics = metrics.assign(collision=0.0, out_of_track_per_min=1.0, failures_per_min=1.0)
    notes: list[str] = []
    recs = count_records(metrics, {"robustness": (1, 2)}, notes, ORDER)
    assert len(recs) == 2 and all(np.isnan(r["p"]) for r in recs)
    assert notes[0].startswith("Out-of-track incidents as counts (sessions 1 and 2): no event")
    assert notes[0].endswith("the ANOVA of the rate stands alone.")


def test_one_group_or_one_session_is_a_note() -> None:
    data = counts_study(NULL, seed=6)
    assert "fewer than two" in count_interaction(data[data["group"] == "hcsf"])["note"]
    assert "fewer than two" in count_interaction(data[data["session"] == 1])["note"]


def test_the_scope_limits_the_groups_and_is_recorded() -> None:
    data = counts_study(NULL, seed=7)
    metrics = data.rename(columns={"count": "out_of_track", "exposure": "minutes"})
    metrics = metrics.assign(collision=0.0, out_of_track_per_min=1.0, failures_per_min=1.0)
    scope = {"out_of_track_per_min": ("hcsf", "lrsf")}
    recs = count_records(metrics, {"robustness": (1, 2)}, [], ORDER, scope)
    rec = next(r for r in recs if r["measure"] == "out_of_track_per_min")
    assert rec["groups"] == ["hcsf", "lrsf"] and rec["df1"] == 1 and rec["n"] == 50
    assert rec["model"].startswith("GEE, Poisson family") and rec["exposure"] == "minutes"


def test_each_pairs_rate_ratio_contrast_equals_statsmodels_t_test() -> None:
    """The pair's log ratio of rate ratios (a's session 2 / 1 over b's) and its Wald p equal
    statsmodels' formula GEE contrast of the interaction terms; the TOST's 90% CI is the
    estimate ± z₀.₉₅ · se."""
    data = counts_study({**NULL, ("hcsf", 2): 0.2, ("lrsf", 2): 0.35}, seed=5)
    fit = count_interaction(data, ORDER)
    reference = smf.gee(
        "count ~ C(group, Treatment('hcsf')) * C(session)",
        groups="participant",
        data=data,
        offset=np.log(data["exposure"]),
        family=sm.families.Poisson(),
        cov_struct=sm.cov_struct.Exchangeable(),
    ).fit(cov_type="bias_reduced")
    names = list(reference.params.index)
    lrsf, none = (names.index(n) for n in names if ":" in n)  # interactions vs hcsf (reference)
    pairs = {(q["a"], q["b"]): q for q in fit["pairs"]}
    assert list(pairs) == [("hcsf", "lrsf"), ("hcsf", "unassisted"), ("lrsf", "unassisted")]
    for pair, weights in {
        ("hcsf", "lrsf"): {lrsf: -1.0},
        ("lrsf", "unassisted"): {lrsf: 1.0, none: -1.0},
    }.items():
        contrast = np.zeros(len(names))
        for i, w in weights.items():
            contrast[i] = w
        ref = reference.t_test(contrast)
        assert pairs[pair]["log_ratio"] == pytest.approx(float(np.squeeze(ref.effect)), rel=1e-5)
        assert pairs[pair]["p"] == pytest.approx(float(np.squeeze(ref.pvalue)), rel=1e-4)
    hl = pairs[("hcsf", "lrsf")]
    assert hl["log_ratio"] < 0  # HCSF's rate fell more than LRSF's
    assert hl["ci"] == pytest.approx([hl["log_ratio"] - 1.6449 * hl["se"],
                                      hl["log_ratio"] + 1.6449 * hl["se"]], rel=1e-4)  # fmt: skip

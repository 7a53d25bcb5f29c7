"""Each test against published values or an independent implementation (pingouin, scipy,
statsmodels: the same numbers SPSS, JASP and R report)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from hcsf_analysis.stats import (
    assumption_checks,
    cohen_d_ci,
    cronbach_alpha,
    cronbach_alpha_clustered,
    holm,
    mixed_anova,
    one_way_anova,
    simple_main_effects,
    tost,
    tukey_hsd,
)

pytestmark = pytest.mark.filterwarnings("ignore")


@pytest.fixture(scope="module")
def pg():
    """pingouin, imported when a test needs it rather than when the tests are collected
    (it pulls in statsmodels, matplotlib and seaborn: seconds on a busy machine)."""
    import pingouin

    return pingouin


@pytest.fixture(scope="module")
def hair(pg) -> pd.DataFrame:
    """Pain threshold per hair colour (McClave & Dietrich 1991), unequal n (5, 5, 5, 4)."""
    return pg.read_dataset("anova")


def test_one_way_anova_matches_the_textbook(hair: pd.DataFrame) -> None:
    r = one_way_anova(hair["Pain threshold"], hair["Hair color"])
    # published: F(3, 15) = 6.79, p = .0041
    assert (r["df1"], r["df2"]) == (3, 15)
    assert r["F"] == pytest.approx(6.791407, abs=1e-6)
    assert r["p"] == pytest.approx(0.004114, abs=1e-6)
    assert r["np2"] == pytest.approx(0.575962, abs=1e-6)
    groups = [g["Pain threshold"].to_numpy() for _, g in hair.groupby("Hair color")]
    f, p = sps.f_oneway(*groups)
    assert r["F"] == pytest.approx(f) and r["p"] == pytest.approx(p)


def test_one_way_anova_degenerate_cases() -> None:
    assert np.isnan(one_way_anova([1.0, 2.0], ["a", "a"])["F"])  # one group
    assert np.isnan(one_way_anova([1.0, 1.0, 1.0, 1.0], ["a", "a", "b", "b"])["p"])  # constant
    r = one_way_anova([1.0, 1.0, 2.0, 2.0], ["a", "a", "b", "b"])  # no within variance
    assert r["F"] == np.inf and r["p"] == 0.0


def test_tukey_kramer_matches_pingouin_statsmodels_and_scipy(pg, hair: pd.DataFrame) -> None:
    ours = tukey_hsd(hair["Pain threshold"], hair["Hair color"])
    ping = pg.pairwise_tukey(hair, dv="Pain threshold", between="Hair color")
    np.testing.assert_allclose(ours["diff"], ping["diff"])
    np.testing.assert_allclose(ours["se"], ping["se"])
    np.testing.assert_allclose(ours["p"], ping["p_tukey"], atol=1e-6)
    from statsmodels.stats.multicomp import pairwise_tukeyhsd

    sm_res = pairwise_tukeyhsd(hair["Pain threshold"], hair["Hair color"])
    np.testing.assert_allclose(ours["p"], sm_res.pvalues, atol=1e-3)  # statsmodels rounds
    # statsmodels reports meandiff = mean_b − mean_a
    np.testing.assert_allclose(ours["diff"], -sm_res.meandiffs)
    levels = sorted(hair["Hair color"].unique())
    sp = sps.tukey_hsd(*[hair.loc[hair["Hair color"] == g, "Pain threshold"] for g in levels])
    pairs = [(levels.index(a), levels.index(b)) for a, b in zip(ours["a"], ours["b"], strict=True)]
    np.testing.assert_allclose(ours["p"], [sp.pvalue[i, j] for i, j in pairs], atol=1e-6)
    # The simultaneous 95% interval: statsmodels' (of mean_b − mean_a, hence the flip) and
    # scipy's (of mean_i − mean_j for the pair's indices).
    np.testing.assert_allclose(ours["ci_low"], -sm_res.confint[:, 1], rtol=1e-6)
    np.testing.assert_allclose(ours["ci_high"], -sm_res.confint[:, 0], rtol=1e-6)
    ci = sp.confidence_interval(0.95)
    np.testing.assert_allclose(ours["ci_low"], [ci.low[i, j] for i, j in pairs], rtol=1e-4)
    np.testing.assert_allclose(ours["ci_high"], [ci.high[i, j] for i, j in pairs], rtol=1e-4)


def test_tukey_pair_order_follows_the_given_order() -> None:
    t = tukey_hsd([1, 2, 3, 4, 5, 6], ["lrsf", "lrsf", "hcsf", "hcsf", "x", "x"], ("hcsf", "lrsf"))
    assert list(zip(t["a"], t["b"], strict=True)) == [
        ("hcsf", "lrsf"),
        ("hcsf", "x"),
        ("lrsf", "x"),
    ]
    assert t["diff"].iloc[0] == pytest.approx(2.0)


@pytest.fixture(scope="module")
def balanced(pg) -> pd.DataFrame:
    """pingouin's memory scores, two groups of 30, first two time points."""
    return pg.read_dataset("mixed_anova").query("Time != 'June'")


@pytest.fixture(scope="module")
def unbalanced(pg) -> pd.DataFrame:
    """pingouin's unbalanced memory scores: groups of 7, 10 and 9, time points T0 and T1."""
    return pg.read_dataset("mixed_anova_unbalanced").query("Time in ['T0', 'T1']")


def _pingouin(data: pd.DataFrame) -> pd.DataFrame:
    import pingouin as pg

    return pg.mixed_anova(data, dv="Scores", within="Time", subject="Subject", between="Group")


@pytest.mark.parametrize("ss_type", [2, 3])
def test_mixed_anova_on_balanced_data_matches_pingouin(
    balanced: pd.DataFrame, ss_type: int
) -> None:
    ours = mixed_anova(balanced, "Scores", "Time", "Subject", "Group", ss_type=ss_type)
    ref = _pingouin(balanced)
    assert ours["effect"].tolist() == ["group", "session", "interaction"]
    np.testing.assert_allclose(ours["F"], ref["F"], rtol=1e-9)
    np.testing.assert_allclose(ours["p"], ref["p_unc"], rtol=1e-9)
    np.testing.assert_allclose(ours["np2"], ref["np2"], rtol=1e-9)
    np.testing.assert_allclose(ours["ss"], ref["SS"], rtol=1e-9)
    assert ours["df2"].tolist() == [58, 58, 58]


def test_mixed_anova_type2_on_unbalanced_data_is_pingouin(unbalanced: pd.DataFrame) -> None:
    ours = mixed_anova(unbalanced, "Scores", "Time", "Subject", "Group", ss_type=2)
    ref = _pingouin(unbalanced)
    np.testing.assert_allclose(ours["F"], ref["F"], rtol=1e-9)
    np.testing.assert_allclose(ours["p"], ref["p_unc"], rtol=1e-9)


def test_mixed_anova_type3_on_unbalanced_data_matches_a_type3_regression(
    unbalanced: pd.DataFrame,
) -> None:
    """Type III (afex/SPSS) from an independent fit: the session effect is the intercept of
    d ~ group with sum-to-zero contrasts (car::Anova(type = 3)); group and interaction
    equal pingouin's."""
    import statsmodels.api as sm
    import statsmodels.formula.api as smf

    ours = mixed_anova(unbalanced, "Scores", "Time", "Subject", "Group", ss_type=3)
    ours = ours.set_index("effect")
    wide = unbalanced.pivot_table(index=["Subject", "Group"], columns="Time", values="Scores")
    wide = wide.reset_index()
    wide["d"] = wide["T1"] - wide["T0"]
    fit = smf.ols("d ~ C(Group, Sum)", data=wide).fit()
    table = sm.stats.anova_lm(fit, typ=3)
    assert ours.loc["session", "F"] == pytest.approx(table.loc["Intercept", "F"], rel=1e-9)
    assert ours.loc["session", "p"] == pytest.approx(table.loc["Intercept", "PR(>F)"], rel=1e-9)
    assert ours.loc["interaction", "F"] == pytest.approx(table.loc["C(Group, Sum)", "F"], rel=1e-9)
    ref = _pingouin(unbalanced).set_index("Source")
    assert ours.loc["group", "F"] == pytest.approx(ref.loc["Group", "F"], rel=1e-9)
    assert ours.loc["interaction", "p"] == pytest.approx(ref.loc["Interaction", "p_unc"], rel=1e-9)
    # Type II and III differ in the session effect when the groups are unequal
    assert ours.loc["session", "F"] != pytest.approx(ref.loc["Time", "F"], rel=1e-3)


def test_mixed_anova_type3_by_hand_on_a_tiny_unbalanced_design() -> None:
    """Groups of 2 and 3 with change scores (1, 3) and (0, 0, 3): the unweighted mean of the
    group means is (2 + 1) / 2 = 1.5, MSE_d = (2 + 6) / 3, Σ1/n / k² = (1/2 + 1/3) / 4,
    so F = 1.5² / (8/3 · 5/24) = 4.05 on (1, 3)."""
    rows = []
    for subject, (group, d) in enumerate([("a", 1), ("a", 3), ("b", 0), ("b", 0), ("b", 3)]):
        rows += [(subject, group, 1, 10.0), (subject, group, 2, 10.0 + d)]
    data = pd.DataFrame(rows, columns=["participant", "group", "session", "y"])
    r = mixed_anova(data, "y").set_index("effect")
    assert r.loc["session", "F"] == pytest.approx(4.05)
    assert (r.loc["session", "df1"], r.loc["session", "df2"]) == (1, 3)
    assert r.loc["session", "p"] == pytest.approx(sps.f.sf(4.05, 1, 3))


def test_mixed_anova_uses_complete_subjects_only(pg, balanced: pd.DataFrame) -> None:
    dropped = balanced[~((balanced["Subject"] == 0) & (balanced["Time"] == "August"))]
    r = mixed_anova(dropped, "Scores", "Time", "Subject", "Group")
    assert r["n"].iloc[0] == 59 and r["df2"].iloc[0] == 57
    with pytest.raises(ValueError, match="exactly 2 levels"):
        mixed_anova(pg.read_dataset("mixed_anova"), "Scores", "Time", "Subject", "Group")


def test_simple_main_effects_are_one_way_anovas_per_session(pg, unbalanced: pd.DataFrame) -> None:
    sme = simple_main_effects(unbalanced, "Scores", "Time", "Subject", "Group")
    for _, row in sme.iterrows():
        ref = pg.anova(unbalanced[unbalanced["Time"] == row["Time"]], dv="Scores", between="Group")
        assert row["F"] == pytest.approx(ref["F"].iloc[0])
        assert row["p"] == pytest.approx(ref["p_unc"].iloc[0])
        assert row["df2"] == 26 - 3  # N − k


def test_cronbach_alpha_matches_the_formula_and_feldt_interval() -> None:
    rng = np.random.default_rng(3)
    latent = rng.normal(size=60)
    items = pd.DataFrame({"a": latent + rng.normal(size=60), "b": latent + rng.normal(size=60)})
    alpha, ci = cronbach_alpha(items)
    k, n = 2, len(items)
    by_hand = k / (k - 1) * (1 - items.var(ddof=1).sum() / items.sum(axis=1).var(ddof=1))
    assert alpha == pytest.approx(by_hand)
    df1, df2 = n - 1, (n - 1) * (k - 1)
    lower = 1 - (1 - by_hand) * sps.f.isf(0.025, df1, df2)
    upper = 1 - (1 - by_hand) * sps.f.isf(0.975, df1, df2)
    np.testing.assert_allclose(ci, [lower, upper], atol=5e-4)  # pingouin rounds to 3 places


def test_cronbach_alpha_drops_incomplete_rows_like_r_psych(pg) -> None:
    """R: psych::alpha(data, use = "complete.obs") gives 0.8017 on this dataset (quoted in
    pingouin's documentation). The Feldt interval uses the complete rows' n (pingouin's
    listwise option keeps the original n there, hence its narrower [0.581, 0.933])."""
    data = pg.read_dataset("cronbach_wide_missing")
    alpha, ci = cronbach_alpha(data)
    assert alpha == pytest.approx(0.801695, abs=1e-6)
    n, k = len(data.dropna()), data.shape[1]
    lower = 1 - (1 - alpha) * sps.f.isf(0.025, n - 1, (n - 1) * (k - 1))
    assert ci[0] == pytest.approx(lower, abs=5e-4)
    assert np.isnan(cronbach_alpha(data.dropna().iloc[:2])[0])


def test_tost_matches_statsmodels_and_pingouin(pg) -> None:
    """Welch TOST: the same p as statsmodels' ttost_ind(usevar="unequal") and pingouin's
    tost(correction=True) (R TOSTER's default); the 90% CI is scipy's Welch interval."""
    from statsmodels.stats.weightstats import ttost_ind

    rng = np.random.default_rng(1)
    a, b = rng.normal(0.0, 1.0, 40), rng.normal(0.3, 1.5, 30)
    r = tost(a, b, margin=0.8)
    p_sm, lower, upper = ttost_ind(a, b, -0.8, 0.8, usevar="unequal")
    assert r["p"] == pytest.approx(p_sm, rel=1e-10)
    assert (r["t_lower"], r["df"]) == pytest.approx((lower[0], lower[2]), rel=1e-10)
    assert r["t_upper"] == pytest.approx(upper[0], rel=1e-10)
    assert r["p"] == pytest.approx(pg.tost(a, b, bound=0.8, correction=True)["pval"].iloc[0])
    ci = sps.ttest_ind(a, b, equal_var=False).confidence_interval(0.90)
    assert (r["ci_low"], r["ci_high"]) == pytest.approx((ci.low, ci.high), rel=1e-10)


def test_tost_shows_equivalence_exactly_when_the_90_ci_lies_inside_the_margin() -> None:
    rng = np.random.default_rng(2)
    for _ in range(50):
        a, b = rng.normal(0.0, 1.0, 25), rng.normal(rng.uniform(-0.6, 0.6), 1.0, 25)
        r = tost(a, b, margin=0.5)
        inside = r["ci_low"] > -0.5 and r["ci_high"] < 0.5
        assert (r["p"] < 0.05) == inside


def test_tost_of_too_few_values_is_not_computed() -> None:
    assert np.isnan(tost([1.0], [1.0, 2.0], margin=1.0)["p"])
    assert np.isnan(tost([1.0, 1.0], [1.0, 1.0], margin=1.0)["p"])  # no spread


def test_holm_matches_r_p_adjust() -> None:
    """R: p.adjust(c(0.01, 0.04, 0.03, 0.005), "holm") = 0.03 0.06 0.06 0.02; and
    p.adjust(c(0.02, 0.5, 0.001), "holm") = 0.04 0.50 0.003 (capped at 1, monotone)."""
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.02, 0.5, 0.001]) == pytest.approx([0.04, 0.5, 0.003])
    assert holm([0.6, 0.9]) == pytest.approx([1.0, 1.0])
    from statsmodels.stats.multitest import multipletests

    p = np.random.default_rng(0).uniform(0, 0.2, 30)
    assert holm(p) == pytest.approx(multipletests(p, method="holm")[1])


def test_holm_leaves_missing_p_values_out_of_the_family() -> None:
    out = holm([0.01, np.nan, 0.02])
    assert np.isnan(out[1]) and out[[0, 2]] == pytest.approx([0.02, 0.02])
    assert holm([0.03]) == pytest.approx([0.03])  # a family of one: unadjusted


def test_cohen_d_interval_matches_pingouin(pg) -> None:
    for d, na, nb in ((0.5, 20, 25), (-1.2, 29, 25), (0.0, 10, 10)):
        low, high = cohen_d_ci(d, na, nb)
        np.testing.assert_allclose([low, high], pg.compute_esci(d, na, nb, eftype="cohen"),
                                   atol=0.005)  # fmt: skip
    assert np.isnan(cohen_d_ci(np.nan, 10, 10)[0])


def _repeated_items(participants: int, sessions: int, seed: int) -> tuple[pd.DataFrame, np.ndarray]:
    rng = np.random.default_rng(seed)
    person = np.repeat(rng.normal(size=participants), sessions)
    who = np.repeat(np.arange(participants), sessions)
    items = pd.DataFrame({"a": person + rng.normal(0, 0.8, len(who)),
                          "b": person + rng.normal(0, 0.8, len(who))})  # fmt: skip
    return items, who


def test_clustered_alpha_is_the_pooled_alpha_with_a_bootstrap_over_participants() -> None:
    items, who = _repeated_items(30, 3, seed=4)
    alpha, ci = cronbach_alpha_clustered(items, who, n_boot=2000, seed=7)
    assert alpha == pytest.approx(cronbach_alpha(items)[0], abs=1e-12)
    assert ci[0] < alpha < ci[1]
    again = cronbach_alpha_clustered(items, who, n_boot=2000, seed=7)[1]
    np.testing.assert_array_equal(ci, again)  # seeded: the same interval every run
    # One replicate by hand: draw participants, take all their rows, alpha of those.
    rng = np.random.default_rng(11)
    counts = rng.multinomial(30, np.full(30, 1 / 30))
    rows = np.concatenate([np.flatnonzero(who == p).repeat(c) for p, c in enumerate(counts)])
    by_hand = cronbach_alpha(items.iloc[rows].reset_index(drop=True))[0]
    from hcsf_analysis.stats import _alpha_from_sums

    x = np.column_stack([items.to_numpy(), items.sum(axis=1).to_numpy()])
    w = counts[who].astype(float)
    one = _alpha_from_sums(w.sum(keepdims=True), (w @ x)[None], (w @ x**2)[None], 2)[0]
    assert one == pytest.approx(by_hand, abs=1e-3)  # pingouin rounds alpha to 6 places


def test_the_clustered_interval_is_wider_than_feldts_when_rows_repeat_people() -> None:
    """Feldt's interval treats the 3 × 40 rows as 120 independent people; resampling the
    40 participants gives the honest, wider interval (checked over 20 seeds)."""
    wider = 0
    for seed in range(20):
        items, who = _repeated_items(40, 3, seed)
        _, feldt = cronbach_alpha(items)
        _, boot = cronbach_alpha_clustered(items, who, n_boot=500, seed=seed)
        wider += (boot[1] - boot[0]) > (feldt[1] - feldt[0])
    assert wider >= 16


def test_assumption_checks_are_shapiro_on_residuals_and_brown_forsythe(hair) -> None:
    """Residuals of the one-way model into scipy's Shapiro–Wilk; Levene about the medians
    (Brown–Forsythe, R car::leveneTest's default) across the groups."""
    y, g = hair["Pain threshold"], hair["Hair color"]
    c = assumption_checks(y, g)
    resid = y - y.groupby(g).transform("mean")
    w, p = sps.shapiro(resid)
    assert (c["normality_W"], c["normality_p"]) == pytest.approx((w, p))
    f, p = sps.levene(*[v.to_numpy() for _, v in y.groupby(g)], center="median")
    assert (c["variance_F"], c["variance_p"]) == pytest.approx((f, p))


def test_assumption_checks_flag_skewed_counts_and_pass_normal_data() -> None:
    rng = np.random.default_rng(5)
    groups = np.repeat(["a", "b", "c"], 30)
    counts = rng.poisson(np.repeat([0.2, 0.5, 3.0], 30))
    skewed = assumption_checks(counts, groups)
    assert skewed["normality_p"] < 0.05 and skewed["variance_p"] < 0.05
    normal = assumption_checks(rng.normal(size=90), groups)
    assert normal["normality_p"] > 0.05 and normal["variance_p"] > 0.05
    assert np.isnan(assumption_checks([1.0, 1.0, 1.0], ["a", "b", "b"])["normality_p"])

"""Statistical tests of the paper: one-way ANOVA, Tukey–Kramer HSD, the 2-level mixed
ANOVA (Type III from difference scores, Type II through pingouin), simple main effects
and Cronbach's alpha; and what the verdicts need besides: the two one-sided tests of
equivalence (TOST, Welch), Holm's adjustment, Cohen's d's interval and a
participant-clustered bootstrap interval of Cronbach's alpha.

Each function takes plain arrays or a tidy frame and returns plain numbers, so that a
reviewer can re-run any of them in SPSS, JASP or R and compare.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from hcsf_analysis.summary_stats import (
    anova_from_summary,
    f_sf,
    t_ppf,
    tost_from_summary,
    tukey_from_summary,
)

__all__ = [
    "assumption_checks",
    "cohen_d_ci",
    "cronbach_alpha",
    "cronbach_alpha_clustered",
    "holm",
    "mixed_anova",
    "one_way_anova",
    "simple_main_effects",
    "tost",
    "tukey_hsd",
]


def _frame(values: Any, groups: Any) -> pd.DataFrame:
    """The values (y) and their groups (g), rows with a missing value or group dropped."""
    frame = pd.DataFrame({"y": np.asarray(values, dtype="float64"), "g": np.asarray(groups)})
    return frame.dropna()


def _ordered_levels(groups: pd.Series, order: tuple[str, ...] | None) -> list[str]:
    present = list(pd.unique(groups))
    if order is None:
        return sorted(present)
    return [g for g in order if g in present] + sorted(set(present) - set(order))


def one_way_anova(values: Any, groups: Any) -> dict[str, float]:
    """One-way between-groups ANOVA.

    Parameters
    ----------
    values : array-like of float
        The dependent variable (NaNs are dropped with their group label).
    groups : array-like of str
        Group label of each value.

    Returns
    -------
    dict
        ``df1`` (k − 1), ``df2`` (N − k), ``F``, ``p``, ``np2`` (η²p = SS_b / (SS_b + SS_w),
        equal to η² here), ``ss_between``, ``ss_within``, ``n``. F and p are NaN when fewer
        than two groups or no residual degrees of freedom remain, or the data are constant.

    Examples
    --------
    >>> r = one_way_anova([1, 2, 3, 4, 5, 6], ["a", "a", "b", "b", "c", "c"])
    >>> round(r["F"], 3), r["df1"], r["df2"]
    (16.0, 2, 3)
    """
    frame = _frame(values, groups)
    stats = frame.groupby("g")["y"].agg(["size", "mean", "std"])
    return anova_from_summary(stats["mean"], stats["std"], stats["size"])


def tukey_hsd(values: Any, groups: Any, order: tuple[str, ...] | None = None) -> pd.DataFrame:
    """Tukey's HSD for all pairs, Tukey–Kramer for unequal group sizes.

    Parameters
    ----------
    values, groups : array-like
        As in `one_way_anova`.
    order : tuple of str, optional
        Group order; pairs are (a, b) with a before b, ``diff = mean_a − mean_b``
        (pingouin's convention).

    Returns
    -------
    DataFrame
        a, b, mean_a, mean_b, diff, se (= sqrt(MSE (1/n_a + 1/n_b)), as pingouin),
        q (studentized range statistic = |diff| / se · √2), df (N − k) and p (from the
        studentized range distribution with k groups and N − k degrees of freedom);
        ci_low, ci_high (the simultaneous 95% interval of diff, diff ± q₀.₉₅ · se / √2, as
        statsmodels' pairwise_tukeyhsd), k, and d (Cohen's d = diff / √MSE).
    """
    frame = _frame(values, groups)
    levels = _ordered_levels(frame["g"], order)
    stats = frame.groupby("g")["y"].agg(["size", "mean", "std"]).reindex(levels)
    return tukey_from_summary(levels, stats["mean"], stats["std"], stats["size"])


def _wide(
    data: pd.DataFrame, dv: str, within: str, subject: str, between: str
) -> tuple[pd.DataFrame, list[Any]]:
    """Subjects × within-levels table with complete cases only (listwise deletion)."""
    levels = sorted(pd.unique(data[within]))
    if len(levels) != 2:
        raise ValueError(f"mixed_anova needs exactly 2 levels of '{within}', got {levels}")
    wide = data.groupby([subject, between, within], sort=True)[dv].mean().unstack(within)
    wide = wide.dropna().reset_index()
    wide.columns.name = None
    dup = wide[subject].duplicated()
    if dup.any():
        raise ValueError(f"subject {wide[subject][dup].iloc[0]!r} appears in several groups")
    return wide, levels


def _effect(source: str, ss: float, df1: int, ss_err: float, df2: int) -> dict[str, Any]:
    out = {"effect": source, "ss": ss, "df1": df1, "df2": df2, "F": np.nan, "p": np.nan}
    out["np2"] = ss / (ss + ss_err) if ss + ss_err > 0 else np.nan
    if df1 >= 1 and df2 >= 1 and ss_err > 0:
        f = (ss / df1) / (ss_err / df2)
        out.update({"F": f, "p": f_sf(f, df1, df2)})
    return out


def _mixed_type3(wide: pd.DataFrame, levels: list[Any], between: str) -> list[dict[str, Any]]:
    """Type III mixed ANOVA for a 2-level within factor from difference scores.

    With d = y₂ − y₁ and m = (y₁ + y₂) / 2 per subject: the group effect is the one-way
    ANOVA of m, the interaction the one-way ANOVA of d, and the session effect tests the
    unweighted mean of the group means of d against 0 with the pooled error of d.
    """
    y1, y2 = wide[levels[0]].to_numpy(float), wide[levels[1]].to_numpy(float)
    g = wide[between].to_numpy()
    d, m = y2 - y1, (y1 + y2) / 2.0
    a_m, a_d = one_way_anova(m, g), one_way_anova(d, g)
    k, n = a_d["df1"] + 1, a_d["n"]
    ss_err_w = a_d["ss_within"] / 2.0
    sizes = pd.Series(d).groupby(g).agg(["size", "mean"])
    unweighted = float(sizes["mean"].mean())
    ss_session = unweighted**2 / (float((1.0 / sizes["size"]).sum()) / k**2) / 2.0
    return [
        _effect("group", 2.0 * a_m["ss_between"], k - 1, 2.0 * a_m["ss_within"], n - k),
        _effect("session", ss_session, 1, ss_err_w, n - k),
        _effect("interaction", a_d["ss_between"] / 2.0, k - 1, ss_err_w, n - k),
    ]


def _mixed_type2(
    data: pd.DataFrame, dv: str, within: str, subject: str, between: str
) -> list[dict[str, Any]]:
    """Type II mixed ANOVA as pingouin computes it (its only option)."""
    import pingouin as pg

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table = pg.mixed_anova(data=data, dv=dv, within=within, subject=subject, between=between)
    names = {between: "group", within: "session", "Interaction": "interaction"}
    out = []
    for row in table.itertuples(index=False):
        out.append(
            {
                "effect": names[row.Source],
                "ss": float(row.SS),
                "df1": int(row.DF1),
                "df2": int(row.DF2),
                "F": float(row.F),
                "p": float(row.p_unc),
                "np2": float(row.np2),
            }
        )
    return out


def mixed_anova(
    data: pd.DataFrame,
    dv: str,
    within: str = "session",
    subject: str = "participant",
    between: str = "group",
    ss_type: int = 3,
) -> pd.DataFrame:
    """Mixed ANOVA with one 2-level within factor and one between factor.

    Parameters
    ----------
    data : DataFrame
        Long format, one row per subject and within level.
    dv, within, subject, between : str
        Column names.
    ss_type : {3, 2}
        Type III sums of squares (SPSS, JASP, afex default) or Type II (pingouin).
        They differ only in the within main effect when group sizes are unequal.

    Returns
    -------
    DataFrame
        One row per effect (``group``, ``session``, ``interaction``) with ss, df1, df2,
        F, p, np2, and the number of complete subjects ``n``.

    Examples
    --------
    >>> import pingouin as pg  # doctest: +SKIP
    >>> df = pg.read_dataset("mixed_anova").query("Time != 'June'")  # doctest: +SKIP
    >>> mixed_anova(df, "Scores", "Time", "Subject", "Group")  # doctest: +SKIP
    """
    if ss_type not in (2, 3):
        raise ValueError(f"ss_type must be 2 or 3, got {ss_type}")
    cols = [subject, between, within, dv]
    clean = data[cols].dropna(subset=[dv])
    wide, levels = _wide(clean, dv, within, subject, between)
    if ss_type == 3:
        effects = _mixed_type3(wide, levels, between)
    else:
        keep = clean[clean[subject].isin(wide[subject])]
        effects = _mixed_type2(keep, dv, within, subject, between)
    out = pd.DataFrame(effects)
    out["n"] = len(wide)
    out["ss_type"] = ss_type
    return out


def simple_main_effects(
    data: pd.DataFrame,
    dv: str,
    within: str = "session",
    subject: str = "participant",
    between: str = "group",
) -> pd.DataFrame:
    """Between-group effect at each within level: a separate one-way ANOVA per level.

    This equals afex/emmeans' default (``model = "multivariate"``): each level uses its
    own error term with N − k degrees of freedom. Only complete subjects (both levels)
    enter, as in the mixed ANOVA.
    """
    clean = data[[subject, between, within, dv]].dropna(subset=[dv])
    wide, levels = _wide(clean, dv, within, subject, between)
    rows = []
    for level in levels:
        r = one_way_anova(wide[level], wide[between])
        rows.append({within: level, **r})
    return pd.DataFrame(rows)


def cronbach_alpha(items: pd.DataFrame, confidence: float = 0.95) -> tuple[float, np.ndarray]:
    """Cronbach's alpha of the item columns of ``items`` (rows: respondents) with the
    Feldt confidence interval; rows with a missing item are dropped.

    Returns
    -------
    alpha : float
    ci : ndarray of shape (2,)
    """
    import pingouin as pg

    complete = items.dropna()
    if len(complete) < 3 or complete.shape[1] < 2:
        return np.nan, np.array([np.nan, np.nan])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        alpha, ci = pg.cronbach_alpha(data=complete, ci=confidence)
    return float(alpha), np.asarray(ci, dtype="float64")


def tost(x: Any, y: Any, margin: float, alpha: float = 0.05) -> dict[str, float]:
    """Two one-sided Welch t-tests of equivalence: is mean(x) − mean(y) within ±margin?

    H0 is |diff| ≥ margin; the p-value is the larger of the two one-sided p-values, and
    equivalence is shown at level ``alpha`` exactly when the 1 − 2·alpha confidence interval
    of the difference (the 90% CI for alpha = .05) lies inside (−margin, margin). Welch's
    standard error and degrees of freedom, as statsmodels' ``ttost_ind(usevar="unequal")``
    and R TOSTER's default.

    Returns
    -------
    dict
        ``diff``, ``se``, ``df``, ``t_lower`` (against −margin), ``t_upper`` (against
        +margin), ``p``, ``ci_low``, ``ci_high`` (the 1 − 2·alpha interval), ``margin``,
        ``n_a``, ``n_b``, ``d`` (Cohen's d with the pooled SD). NaN where a group has fewer
        than two values or no spread.

    Examples
    --------
    >>> r = tost([4.1, 3.9, 4.0, 4.2, 3.8], [4.0, 4.1, 3.9, 4.0, 4.0], margin=0.5)
    >>> round(r["p"], 5), round(r["ci_low"], 3), round(r["ci_high"], 3)
    (0.00045, -0.153, 0.153)
    """
    a = np.asarray(x, dtype="float64")
    b = np.asarray(y, dtype="float64")
    a, b = a[~np.isnan(a)], b[~np.isnan(b)]
    sd_a = float(a.std(ddof=1)) if len(a) > 1 else np.nan
    sd_b = float(b.std(ddof=1)) if len(b) > 1 else np.nan
    mean_a = float(a.mean()) if len(a) else np.nan
    mean_b = float(b.mean()) if len(b) else np.nan
    return tost_from_summary(mean_a, sd_a, len(a), mean_b, sd_b, len(b), margin, alpha)


def holm(pvalues: Any) -> np.ndarray:
    """Holm's step-down adjustment of a family of p-values (R's ``p.adjust(p, "holm")``);
    NaNs stay NaN and do not count towards the family's size.

    Examples
    --------
    >>> holm([0.01, 0.04, 0.03, 0.005]).round(3).tolist()
    [0.03, 0.06, 0.06, 0.02]
    """
    p = np.asarray(pvalues, dtype="float64")
    out = np.full_like(p, np.nan)
    ok = ~np.isnan(p)
    m = int(ok.sum())
    if m == 0:
        return out
    order = np.argsort(p[ok], kind="stable")
    scaled = p[ok][order] * (m - np.arange(m))
    adjusted = np.minimum(np.maximum.accumulate(scaled), 1.0)
    values = np.empty(m)
    values[order] = adjusted
    out[ok] = values
    return out


def cohen_d_ci(d: float, n_a: int, n_b: int, confidence: float = 0.95) -> tuple[float, float]:
    """Confidence interval of Cohen's d for two independent groups by the normal
    approximation of Hedges & Olkin (1985), se = √((n_a + n_b)/(n_a n_b) + d²/(2(n_a + n_b))),
    with the t quantile on n_a + n_b − 2 degrees of freedom, as pingouin's
    ``compute_esci(eftype="cohen")`` (which rounds to two decimals)."""
    if not np.isfinite(d) or n_a < 2 or n_b < 2:
        return np.nan, np.nan
    se = np.sqrt((n_a + n_b) / (n_a * n_b) + d**2 / (2 * (n_a + n_b)))
    crit = t_ppf(0.5 + confidence / 2, n_a + n_b - 2)
    return float(d - crit * se), float(d + crit * se)


def _alpha_from_sums(n: np.ndarray, s1: np.ndarray, s2: np.ndarray, k: int) -> np.ndarray:
    """Cronbach's alpha from weighted row counts ``n`` and sums (columns: k items, then the
    total) of the values ``s1`` and of their squares ``s2``."""
    var = (s2 - s1**2 / n[:, None]) / (n[:, None] - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return k / (k - 1) * (1 - var[:, :k].sum(axis=1) / var[:, k])


def cronbach_alpha_clustered(
    items: pd.DataFrame,
    clusters: Any,
    n_boot: int = 2000,
    seed: int = 0,
    confidence: float = 0.95,
) -> tuple[float, np.ndarray]:
    """Cronbach's alpha of rows that are not independent (several sessions of the same
    participant) with a percentile bootstrap interval that resamples whole clusters.

    Each of ``n_boot`` replicates draws as many clusters as there are, with replacement
    (numpy ``default_rng(seed)``), and takes every row of each drawn cluster; rows with a
    missing item are dropped first. Vectorised: a replicate is a weight per cluster.

    Returns
    -------
    alpha : float
        The alpha of all the rows (equal to `cronbach_alpha`'s).
    ci : ndarray of shape (2,)
        The ``confidence`` percentile interval of the replicates (NaN below 3 clusters).
    """
    frame = items.assign(_cluster=np.asarray(clusters)).dropna()
    values = frame.drop(columns="_cluster").to_numpy(dtype="float64")
    k = values.shape[1]
    if len(values) < 3 or k < 2:
        return np.nan, np.array([np.nan, np.nan])
    x = np.column_stack([values, values.sum(axis=1)])
    codes, uniques = pd.factorize(frame["_cluster"])
    g = len(uniques)
    per_s1 = np.zeros((g, k + 1))
    per_s2 = np.zeros((g, k + 1))
    np.add.at(per_s1, codes, x)
    np.add.at(per_s2, codes, x**2)
    per_n = np.bincount(codes, minlength=g).astype("float64")
    alpha = float(_alpha_from_sums(per_n.sum(keepdims=True), per_s1.sum(0, keepdims=True),
                                   per_s2.sum(0, keepdims=True), k)[0])  # fmt: skip
    if g < 3:
        return alpha, np.array([np.nan, np.nan])
    rng = np.random.default_rng(seed)
    weights = rng.multinomial(g, np.full(g, 1.0 / g), size=n_boot).astype("float64")
    reps = _alpha_from_sums(weights @ per_n, weights @ per_s1, weights @ per_s2, k)
    tail = (1 - confidence) / 2 * 100
    ci = np.nanpercentile(reps, [tail, 100 - tail])
    return alpha, np.asarray(ci, dtype="float64")


def assumption_checks(values: Any, groups: Any) -> dict[str, float]:
    """The one-way ANOVA's assumptions, checked (a note, not a gate): Shapiro–Wilk on the
    residuals (each value minus its group's mean) and the Brown–Forsythe test of equal
    group variances (Levene's test about the group medians, scipy's ``levene(center=
    "median")``, R's ``car::leveneTest`` default).

    Returns
    -------
    dict
        ``normality_W``, ``normality_p``, ``variance_F``, ``variance_p``; NaN where a test
        cannot run (fewer than 3 residuals, constant data, a group of one).
    """
    frame = pd.DataFrame({"y": np.asarray(values, dtype="float64"), "g": np.asarray(groups)})
    frame = frame.dropna()
    out = dict.fromkeys(["normality_W", "normality_p", "variance_F", "variance_p"], np.nan)
    resid = frame["y"] - frame.groupby("g")["y"].transform("mean")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if len(resid) >= 3 and np.ptp(resid.to_numpy()) > 0:
            w, p = sps.shapiro(resid.to_numpy())
            out.update({"normality_W": float(w), "normality_p": float(p)})
        samples = [g.to_numpy() for _, g in frame.groupby("g")["y"] if len(g) >= 2]
        if len(samples) >= 2 and np.ptp(frame["y"].to_numpy()) > 0:
            f, p = sps.levene(*samples, center="median")
            if np.isfinite(f):
                out.update({"variance_F": float(f), "variance_p": float(p)})
    return out

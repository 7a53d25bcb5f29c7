"""Statistical tests of the paper: one-way ANOVA, Tukey–Kramer HSD, the 2-level mixed
ANOVA (Type III from difference scores, Type II through pingouin), simple main effects
and Cronbach's alpha.

Each function takes plain arrays or a tidy frame and returns plain numbers, so that a
reviewer can re-run any of them in SPSS, JASP or R and compare.
"""

from __future__ import annotations

import warnings
from functools import lru_cache
from itertools import combinations
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

__all__ = [
    "cronbach_alpha",
    "mixed_anova",
    "one_way_anova",
    "simple_main_effects",
    "tukey_hsd",
]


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
    frame = pd.DataFrame({"y": np.asarray(values, dtype="float64"), "g": np.asarray(groups)})
    frame = frame.dropna()
    n = len(frame)
    stats = frame.groupby("g")["y"].agg(["size", "mean"])
    k = len(stats)
    grand = frame["y"].mean() if n else np.nan
    ss_b = float((stats["size"] * (stats["mean"] - grand) ** 2).sum())
    ss_w = float(((frame["y"] - frame["g"].map(stats["mean"])) ** 2).sum())
    df1, df2 = k - 1, n - k
    out = {"df1": df1, "df2": df2, "F": np.nan, "p": np.nan, "np2": np.nan}
    out.update({"ss_between": ss_b, "ss_within": ss_w, "n": n})
    if df1 < 1 or df2 < 1 or ss_b + ss_w <= 0:
        return out
    f = (ss_b / df1) / (ss_w / df2) if ss_w > 0 else np.inf
    out.update({"F": f, "p": float(sps.f.sf(f, df1, df2)), "np2": ss_b / (ss_b + ss_w)})
    return out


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
    frame = pd.DataFrame({"y": np.asarray(values, dtype="float64"), "g": np.asarray(groups)})
    frame = frame.dropna()
    levels = _ordered_levels(frame["g"], order)
    stats = frame.groupby("g")["y"].agg(["size", "mean"]).reindex(levels)
    k, n = len(levels), len(frame)
    df = n - k
    ss_w = float(((frame["y"] - frame["g"].map(stats["mean"])) ** 2).sum())
    mse = ss_w / df if df > 0 else np.nan
    rows = []
    for a, b in combinations(levels, 2):
        diff = stats.at[a, "mean"] - stats.at[b, "mean"]
        se = np.sqrt(mse * (1.0 / stats.at[a, "size"] + 1.0 / stats.at[b, "size"]))
        q = abs(diff) / se * np.sqrt(2.0) if se > 0 else (np.inf if diff else np.nan)
        p = float(sps.studentized_range.sf(q, k, df)) if df > 0 and np.isfinite(q) else np.nan
        if q == np.inf:
            p = 0.0
        half = _q_crit(k, df) * se / np.sqrt(2.0) if df > 0 else np.nan
        rows.append(
            {
                "a": a,
                "b": b,
                "mean_a": stats.at[a, "mean"],
                "mean_b": stats.at[b, "mean"],
                "diff": diff,
                "se": se,
                "q": q,
                "df": df,
                "p": p,
                "ci_low": diff - half,
                "ci_high": diff + half,
                "k": k,
                "d": diff / np.sqrt(mse) if mse > 0 else np.nan,
            }
        )
    columns = ["a", "b", "mean_a", "mean_b", "diff", "se", "q", "df", "p"]
    return pd.DataFrame(rows, columns=[*columns, "ci_low", "ci_high", "k", "d"])


@lru_cache(maxsize=256)
def _q_crit(k: int, df: int, confidence: float = 0.95) -> float:
    """The studentized range quantile of the Tukey interval (cached: one integral each)."""
    return float(sps.studentized_range.ppf(confidence, k, df))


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
        out.update({"F": f, "p": float(sps.f.sf(f, df1, df2))})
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

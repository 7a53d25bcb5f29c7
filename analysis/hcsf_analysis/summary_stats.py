"""The between-group tests from summary statistics: each group's mean, SD and n.

A paper prints means, SDs and group sizes, not the values; these functions run the
report's between-group tests on such numbers, so that a published table can be checked
with the same code the report runs (`hcsf_analysis.stats.one_way_anova`, ``tukey_hsd`` and
``tost`` compute the groups' summaries and call these). SDs are sample SDs (n − 1).

Examples
--------
The paper's Table I (initial skill, HCSF 2.17 ± 0.54 of 29, LRSF 2.21 ± 0.86 of 29, None
2.28 ± 0.68 of 25):

>>> r = anova_from_summary([2.17, 2.21, 2.28], [0.54, 0.86, 0.68], [29, 29, 25])
>>> r["df1"], r["df2"], round(r["F"], 3), round(r["p"], 3)
(2, 80, 0.165, 0.848)
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from itertools import combinations
from typing import Any

import numpy as np
import pandas as pd
from scipy import special
from scipy import stats as sps

__all__ = [
    "TUKEY_COLUMNS",
    "anova_from_summary",
    "f_sf",
    "t_cdf",
    "t_ppf",
    "tost_from_summary",
    "tukey_from_summary",
    "welch_from_summary",
]

TUKEY_COLUMNS: tuple[str, ...] = (
    "a", "b", "mean_a", "mean_b", "diff", "se", "q", "df", "p",
    "ci_low", "ci_high", "k", "d", "n_a", "n_b",
)  # fmt: skip
"""The columns of a Tukey table (`tukey_from_summary`, `hcsf_analysis.stats.tukey_hsd`)."""


def f_sf(f: float, df1: float, df2: float) -> float:
    """scipy.stats.f.sf(f, df1, df2) without its per-call argument handling: the same
    `scipy.special.fdtrc` it calls, so the same number, in a fraction of the time (a
    simulated study of `hcsf power` runs hundreds of these)."""
    if np.isnan(f) or not (df1 > 0 and df2 > 0):
        return float(sps.f.sf(f, df1, df2))
    return 0.0 if f == np.inf else float(special.fdtrc(df1, df2, f))


def t_cdf(t: float, df: float) -> float:
    """scipy.stats.t.cdf(t, df) as `f_sf` is f.sf: its own `scipy.special.stdtr`."""
    if not (np.isfinite(t) and df > 0 and np.isfinite(df)):
        return float(sps.t.cdf(t, df))
    return float(special.stdtr(df, t))


def t_ppf(q: float, df: float) -> float:
    """scipy.stats.t.ppf(q, df) as `f_sf` is f.sf: its own `scipy.special.stdtrit`."""
    if not (0 < q < 1 and df > 0 and np.isfinite(df)):
        return float(sps.t.ppf(q, df))
    return float(special.stdtrit(df, q))


def _arrays(means: Any, sds: Any, ns: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m, s, n = (np.asarray(v, dtype="float64") for v in (means, sds, ns))
    if not m.shape == s.shape == n.shape or m.ndim != 1:
        raise ValueError("means, sds and ns must be three lists of the same length")
    if (n < 1).any() or (np.nan_to_num(s[n > 1], nan=0.0) < 0).any():
        raise ValueError("every group needs n ≥ 1 and an SD ≥ 0")
    return m, s, n


def _ss_within(sds: np.ndarray, ns: np.ndarray) -> float:
    """Σ (n − 1) SD²: a group of one adds nothing (its SD is undefined)."""
    return float(np.where(ns > 1, (ns - 1) * np.nan_to_num(sds, nan=0.0) ** 2, 0.0).sum())


def anova_from_summary(means: Any, sds: Any, ns: Any) -> dict[str, float]:
    """One-way between-groups ANOVA from each group's mean, SD and n.

    Returns
    -------
    dict
        ``df1`` (k − 1), ``df2`` (N − k), ``F``, ``p``, ``np2`` (η²p), ``ss_between``,
        ``ss_within``, ``n``; F and p NaN with fewer than two groups, no residual degree of
        freedom, or no variation at all (as `hcsf_analysis.stats.one_way_anova`).
    """
    m, s, n = _arrays(means, sds, ns)
    total = int(n.sum())
    grand = float((n * m).sum() / total) if total else np.nan
    ss_b = float((n * (m - grand) ** 2).sum())
    ss_w = _ss_within(s, n)
    df1, df2 = len(m) - 1, total - len(m)
    out = {"df1": df1, "df2": df2, "F": np.nan, "p": np.nan, "np2": np.nan}
    out.update({"ss_between": ss_b, "ss_within": ss_w, "n": total})
    if df1 < 1 or df2 < 1 or ss_b + ss_w <= 0:
        return out
    f = (ss_b / df1) / (ss_w / df2) if ss_w > 0 else np.inf
    out.update({"F": f, "p": f_sf(f, df1, df2), "np2": ss_b / (ss_b + ss_w)})
    return out


@lru_cache(maxsize=256)
def _q_crit(k: int, df: int, confidence: float = 0.95) -> float:
    """The studentized range's critical value (cached: the same k and df recur)."""
    return float(sps.studentized_range.ppf(confidence, k, df))


def tukey_from_summary(labels: Sequence[str], means: Any, sds: Any, ns: Any) -> pd.DataFrame:
    """Tukey's HSD for all pairs (Tukey–Kramer for unequal n) from each group's mean, SD
    and n: pairs (a, b) in the order of ``labels``, ``diff = mean_a − mean_b``, MSE pooled
    over every group (df N − k). Columns `TUKEY_COLUMNS`, as `hcsf_analysis.stats.tukey_hsd`."""
    m, s, n = _arrays(means, sds, ns)
    k = len(m)
    df = int(n.sum()) - k
    mse = _ss_within(s, n) / df if df > 0 else np.nan
    rows = []
    for i, j in combinations(range(k), 2):
        diff = m[i] - m[j]
        se = np.sqrt(mse * (1.0 / n[i] + 1.0 / n[j]))
        q = abs(diff) / se * np.sqrt(2.0) if se > 0 else (np.inf if diff else np.nan)
        p = float(sps.studentized_range.sf(q, k, df)) if df > 0 and np.isfinite(q) else np.nan
        if q == np.inf:
            p = 0.0
        half = _q_crit(k, df) * se / np.sqrt(2.0) if df > 0 else np.nan
        rows.append(
            {
                "a": labels[i],
                "b": labels[j],
                "mean_a": m[i],
                "mean_b": m[j],
                "diff": diff,
                "se": se,
                "q": q,
                "df": df,
                "p": p,
                "ci_low": diff - half,
                "ci_high": diff + half,
                "k": k,
                "d": diff / np.sqrt(mse) if mse > 0 else np.nan,
                "n_a": int(n[i]),
                "n_b": int(n[j]),
            }
        )
    return pd.DataFrame(rows, columns=list(TUKEY_COLUMNS))


def welch_from_summary(
    mean_a: float, sd_a: float, n_a: int, mean_b: float, sd_b: float, n_b: int
) -> dict[str, float]:
    """Welch's two-sided t-test of mean_a − mean_b from the two groups' means, SDs and ns.

    Returns
    -------
    dict
        ``diff``, ``se`` (√(SD_a²/n_a + SD_b²/n_b)), ``df`` (Welch–Satterthwaite), ``t``,
        ``p``, ``d`` (Cohen's d with the pooled SD), ``n_a``, ``n_b``; NaN where a group has
        fewer than two values, and all but ``diff`` and ``d`` NaN without spread.

    Examples
    --------
    >>> r = welch_from_summary(5.0, 1.0, 20, 4.0, 2.0, 20)
    >>> round(r["t"], 3), round(r["df"], 2), round(r["p"], 4)
    (2.0, 27.94, 0.0553)
    """
    out = dict.fromkeys(["diff", "se", "df", "t", "p", "d"], np.nan)
    out.update({"n_a": int(n_a), "n_b": int(n_b)})
    if n_a < 2 or n_b < 2:
        return out
    diff = float(mean_a - mean_b)
    pooled = ((n_a - 1) * sd_a**2 + (n_b - 1) * sd_b**2) / (n_a + n_b - 2)
    out.update({"diff": diff, "d": diff / np.sqrt(pooled) if pooled > 0 else np.nan})
    va, vb = sd_a**2 / n_a, sd_b**2 / n_b
    se = float(np.sqrt(va + vb))
    if se == 0:
        return out
    df = float((va + vb) ** 2 / (va**2 / (n_a - 1) + vb**2 / (n_b - 1)))
    t = diff / se
    out.update({"se": se, "df": df, "t": t, "p": 2 * t_cdf(-abs(t), df)})
    return out


def tost_from_summary(
    mean_a: float,
    sd_a: float,
    n_a: int,
    mean_b: float,
    sd_b: float,
    n_b: int,
    margin: float,
    alpha: float = 0.05,
) -> dict[str, float]:
    """Two one-sided Welch t-tests of equivalence from summary statistics: is
    mean_a − mean_b within ±margin? As `hcsf_analysis.stats.tost` (its keys: ``diff``,
    ``se``, ``df``, ``t_lower``, ``t_upper``, ``p``, ``ci_low``, ``ci_high``, ``margin``,
    ``n_a``, ``n_b``, ``d``); equivalence is shown at ``alpha`` exactly when the
    1 − 2·alpha interval lies inside (−margin, margin)."""
    if not margin > 0:
        raise ValueError(f"the equivalence margin must be greater than 0, got {margin}")
    welch = welch_from_summary(mean_a, sd_a, n_a, mean_b, sd_b, n_b)
    out = dict.fromkeys(["t_lower", "t_upper", "p", "ci_low", "ci_high"], np.nan)
    out.update({key: welch[key] for key in ("diff", "se", "df", "d", "n_a", "n_b")})
    out["margin"] = float(margin)
    if not np.isfinite(welch["se"]):
        return out
    diff, se, df = welch["diff"], welch["se"], welch["df"]
    t_lower, t_upper = (diff + margin) / se, (diff - margin) / se
    half = t_ppf(1 - alpha, df) * se
    out.update(
        {
            "t_lower": t_lower,
            "t_upper": t_upper,
            "p": max(t_cdf(-t_lower, df), t_cdf(t_upper, df)),
            "ci_low": diff - half,
            "ci_high": diff + half,
        }
    )
    return out

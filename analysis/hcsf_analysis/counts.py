"""The per-minute incident measures modelled as counts, beside the ANOVA of their rates.

Each rate (failures, out-of-track incidents, collisions near the opponent per minute) is a
count over an exposure time. Here the count itself is modelled: a GEE (generalized
estimating equations, statsmodels ``GEE``) with a Poisson family, log link, offset
log(exposure minutes), participants as clusters with an exchangeable working correlation
and robust (sandwich) standard errors with Mancl and DeRouen's small-sample bias
correction (statsmodels ``cov_type="bias_reduced"``), for group × session. The group × session
interaction is tested by a Wald χ² test; the Pearson dispersion is reported, and when it
exceeds `OVERDISPERSED` a negative-binomial GEE (moment estimate of its α) is fitted too.

Why a GEE and not statsmodels' ``PoissonBayesMixedGLM``: see docs/analysis.md ("Counts
modelled as counts").
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

__all__ = [
    "COUNT_MEASURES",
    "EQUIVALENT_RATIO",
    "OVERDISPERSED",
    "CountMeasure",
    "count_interaction",
    "count_records",
    "pearson_dispersion",
]

OVERDISPERSED = 1.5
"""Pearson dispersion above which the negative-binomial GEE is fitted beside the Poisson."""


EQUIVALENT_RATIO = 1.25
"""The equivalence margin of a pair's ratio of rate ratios (the verdicts' TOST on the count
model): within 0.8–1.25, the conventional bioequivalence band, on the log scale ±log 1.25."""


@dataclass(frozen=True)
class CountMeasure:
    """A rate of the procedure, as a count (sum of event columns) over an exposure column."""

    measure: str
    counts: tuple[str, ...]
    exposure: str
    label: str


COUNT_MEASURES: tuple[CountMeasure, ...] = (
    CountMeasure("out_of_track_per_min", ("out_of_track",), "minutes", "Out-of-track incidents"),
    CountMeasure(
        "collisions_per_min_near_opponent",
        ("collision",),
        "minutes_within",
        "Collisions near the opponent",
    ),
    CountMeasure("failures_per_min", ("out_of_track", "collision"), "minutes", "Failures"),
)

MODEL = (
    "GEE, Poisson family, log link, offset log(exposure minutes), participant clusters, "
    "exchangeable working correlation, robust (sandwich) SE with Mancl–DeRouen bias "
    "correction; Wald χ² of group × session"
)
"""The model in words, as stats.json and the report state it."""


def pearson_dispersion(y: np.ndarray, mu: np.ndarray, n_params: int) -> float:
    """Pearson χ² / residual df of a Poisson fit: about 1 for Poisson data, > 1 when
    overdispersed (NaN without residual degrees of freedom)."""
    df = len(y) - n_params
    if df < 1:
        return float("nan")
    return float(np.sum((y - mu) ** 2 / mu) / df)


def _design(frame: pd.DataFrame, order: Sequence[str]) -> tuple[np.ndarray, list[str], int]:
    """Treatment-coded group × session design (first group and first session reference);
    the names of the columns and the index of the first interaction column."""
    groups = [g for g in order if g in set(frame["group"])]
    sessions = sorted(pd.unique(frame["session"]))
    cols = [np.ones(len(frame))]
    names = ["intercept"]
    for g in groups[1:]:
        cols.append((frame["group"] == g).to_numpy(float))
        names.append(f"group[{g}]")
    for s in sessions[1:]:
        cols.append((frame["session"] == s).to_numpy(float))
        names.append(f"session[{s}]")
    first_inter = len(cols)
    for g in groups[1:]:
        for s in sessions[1:]:
            cols.append(((frame["group"] == g) & (frame["session"] == s)).to_numpy(float))
            names.append(f"group[{g}]:session[{s}]")
    return np.column_stack(cols), names, first_inter


def _empty_cells(frame: pd.DataFrame) -> list[str]:
    """Group × session cells without a single event, where a log rate is −∞."""
    sums = frame.groupby(["group", "session"])["count"].sum()
    return [f"{g} in session {s}" for (g, s), total in sums.items() if total == 0]


def _fit(frame: pd.DataFrame, x: np.ndarray, family: Any) -> Any:
    """The GEE of ``count`` on ``x`` with the exposure offset, clustered by participant."""
    import statsmodels.api as sm

    model = sm.GEE(
        frame["count"].to_numpy(float),
        x,
        groups=pd.factorize(frame["participant"])[0],
        offset=np.log(frame["exposure"].to_numpy(float)),
        family=family,
        cov_struct=sm.cov_struct.Exchangeable(),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return model.fit(maxiter=100, cov_type="bias_reduced")


def _wald(result: Any, first: int) -> tuple[float, int, float]:
    """Wald χ², df and p of the interaction columns (bias-reduced robust covariance)."""
    beta = np.asarray(result.params)[first:]
    cov = np.asarray(result.cov_params())[first:, first:]
    chi2 = float(beta @ np.linalg.solve(cov, beta))
    return chi2, len(beta), float(sps.chi2.sf(chi2, len(beta)))


def _pair_contrasts(
    result: Any, names: list[str], groups: list[str], later: Any, alpha: float = 0.05
) -> list[dict[str, Any]]:
    """Every pair's (a before b) log ratio of rate ratios, later session / first session
    of a over that of b, with its robust SE, two-sided Wald p and its TOST against
    ±log `EQUIVALENT_RATIO` (the 1 − 2·alpha interval; two sessions: one column each)."""
    beta = np.asarray(result.params)
    cov = np.asarray(result.cov_params())
    column = {g: names.index(f"group[{g}]:session[{later}]") for g in groups[1:]}
    margin = float(np.log(EQUIVALENT_RATIO))
    z_tost = float(sps.norm.ppf(1 - alpha))
    out = []
    for i, a in enumerate(groups):
        for b in groups[i + 1 :]:
            c = np.zeros(len(beta))
            if a in column:
                c[column[a]] += 1.0
            if b in column:
                c[column[b]] -= 1.0
            est, se = float(c @ beta), float(np.sqrt(c @ cov @ c))
            z = est / se if se > 0 else np.nan
            p_tost = max(sps.norm.sf((est + margin) / se), sps.norm.cdf((est - margin) / se))
            out.append(
                {
                    "a": a, "b": b, "log_ratio": est, "se": se, "z": z,
                    "p": float(2 * sps.norm.sf(abs(z))), "tost_p": float(p_tost),
                    "ci": [est - z_tost * se, est + z_tost * se], "margin": margin,
                }
            )  # fmt: skip
    return out


def _nb_alpha(y: np.ndarray, mu: np.ndarray, n_params: int) -> float:
    """Moment estimate of the negative binomial's α (Var = μ + α μ²), Cameron & Trivedi:
    Σ((y − μ)² − y) / μ² over the residual df; at least 1e-3."""
    df = max(len(y) - n_params, 1)
    return max(float(np.sum(((y - mu) ** 2 - y) / mu**2) / df), 1e-3)


def count_interaction(frame: pd.DataFrame, order: Sequence[str] | None = None) -> dict[str, Any]:
    """The group × session interaction of a count with exposure, by the Poisson GEE.

    Parameters
    ----------
    frame : DataFrame
        participant, group, session, count (events), exposure (minutes > 0); rows with a
        missing count or no exposure are dropped.
    order : sequence of str, optional
        Group order; the first present group is the reference.

    Returns
    -------
    dict
        ``chi2``, ``df1``, ``p`` (Wald test, bias-reduced robust SE), ``dispersion`` (Pearson χ² / df
        of the Poisson fit), ``params`` (name → log rate-ratio), ``n`` (participants),
        ``rows``, ``pairs`` (each pair of groups, a before b in ``order``: ``log_ratio``, the
        log of a's rate ratio later / first session over b's, its ``se``, ``z``, ``p``, and
        ``tost_p`` with the 90% ``ci`` against ±``margin`` = log `EQUIVALENT_RATIO`), and when
        overdispersed ``nb_alpha``, ``nb_chi2``, ``nb_p``; or ``note``
        (with NaN statistics) when the model cannot be fitted: fewer than two groups or
        sessions, or a group × session cell without an event.
    """
    import statsmodels.api as sm

    data = frame.dropna(subset=["count", "exposure", "group"])
    data = data[data["exposure"] > 0].reset_index(drop=True)
    order = list(order) if order is not None else sorted(pd.unique(data["group"]))
    order += sorted(set(data["group"]) - set(order))
    out: dict[str, Any] = {"chi2": np.nan, "df1": None, "p": np.nan, "dispersion": np.nan}
    out.update({"n": int(data["participant"].nunique()), "rows": len(data), "note": None})
    if data["group"].nunique() < 2 or data["session"].nunique() < 2:
        out["note"] = "fewer than two groups or sessions with exposure"
        return out
    empty = _empty_cells(data)
    if empty:
        out["note"] = (
            f"no event in {', '.join(empty)} (a log rate of −∞: the Poisson model has no "
            "finite fit)"
        )
        return out
    x, names, first = _design(data, order)
    result = _fit(data, x, sm.families.Poisson())
    y, mu = data["count"].to_numpy(float), np.asarray(result.fittedvalues)
    out["chi2"], out["df1"], out["p"] = _wald(result, first)
    out["dispersion"] = pearson_dispersion(y, mu, x.shape[1])
    out["params"] = dict(zip(names, np.asarray(result.params).tolist(), strict=True))
    sessions = sorted(pd.unique(data["session"]))
    if len(sessions) == 2:
        present = [g for g in order if g in set(data["group"])]
        out["pairs"] = _pair_contrasts(result, names, present, sessions[1])
    if out["dispersion"] > OVERDISPERSED:
        alpha = _nb_alpha(y, mu, x.shape[1])
        nb = _fit(data, x, sm.families.NegativeBinomial(alpha=alpha))
        out["nb_alpha"] = alpha
        out["nb_chi2"], _, out["nb_p"] = _wald(nb, first)
    return out


def _count_frame(metrics: pd.DataFrame, m: CountMeasure) -> pd.DataFrame | None:
    """participant, group, session, count, exposure of one measure (None: columns absent)."""
    need = {"participant", "group", "session", m.exposure, *m.counts}
    if metrics.empty or not need <= set(metrics.columns) or metrics[m.measure].isna().all():
        return None
    out = metrics[["participant", "group", "session"]].copy()
    out["count"] = metrics[list(m.counts)].sum(axis=1, min_count=len(m.counts))
    out["exposure"] = metrics[m.exposure]
    return out


def _record(metric: str, m: CountMeasure, sessions: Sequence[int], fit: dict[str, Any],
            test: str, groups: list[str] | None) -> dict[str, Any]:  # fmt: skip
    """One stats.json record of a count model's interaction test."""
    from hcsf_analysis.labels import stars
    from hcsf_analysis.procedure import RECORD_KEYS

    rec: dict[str, Any] = dict.fromkeys(RECORD_KEYS)
    nb = test == "gee_negbin"
    p = fit["nb_p"] if nb else fit["p"]
    rec.update(
        {
            "metric": metric,
            "measure": m.measure,
            "test": test,
            "effect": "interaction",
            "df1": fit["df1"],
            "chi2": fit["nb_chi2"] if nb else fit["chi2"],
            "p": p,
            "n": fit["n"],
            "sessions": list(sessions),
            "model": MODEL.replace("Poisson family", "negative binomial family") if nb else MODEL,
            "exposure": m.exposure,
            "counts": list(m.counts),
            "dispersion": fit["dispersion"],
            "overdispersed": bool(fit["dispersion"] > OVERDISPERSED),
            "nb_alpha": fit.get("nb_alpha"),
            "pairs": None if nb else fit.get("pairs"),
            "note": fit["note"],
            "stars": stars(p),
        }
    )
    if groups is not None:
        rec["groups"] = groups
    return rec


def count_records(
    metrics: pd.DataFrame,
    session_pairs: Mapping[str, Sequence[int]],
    notes: list[str],
    order: Sequence[str] | None = None,
    scope: Mapping[str, Sequence[str]] | None = None,
) -> list[dict[str, Any]]:
    """The count model of every incident measure for each (metric, session pair), e.g.
    ``{"robustness": (1, 2), "over_reliance": (1, 3)}``: a ``gee_poisson`` record per
    measure, a ``gee_negbin`` one beside it where overdispersed, a note where a model
    cannot be fitted."""
    recs: list[dict[str, Any]] = []
    for metric, sessions in session_pairs.items():
        for m in COUNT_MEASURES:
            frame = _count_frame(metrics, m)
            if frame is None:
                continue
            frame = frame[frame["session"].isin(list(sessions))]
            groups = list(scope[m.measure]) if scope and m.measure in scope else None
            if groups is not None:
                frame = frame[frame["group"].isin(groups)]
            fit = count_interaction(frame, order)
            pair = f"sessions {sessions[0]} and {sessions[1]}"
            if fit["note"]:
                notes.append(
                    f"{m.label} as counts ({pair}): {fit['note']}; count model not fitted, "
                    "the ANOVA of the rate stands alone."
                )
            recs.append(_record(metric, m, sessions, fit, "gee_poisson", groups))
            if "nb_p" in fit:
                recs.append(_record(metric, m, sessions, fit, "gee_negbin", groups))
    return recs

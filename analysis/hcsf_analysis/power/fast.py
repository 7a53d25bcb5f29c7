"""The report's procedure on a simulated study's arrays: the records `hcsf power` judges.

`hcsf_analysis.procedure.run_procedure` works on tidy frames, which costs a simulated
study most of its time in pandas. A simulated study is complete and in a known order
(participants in id order, one value per participant and session where the pilot has
the cell), so the same tests run here on numpy arrays, through the same formulas
(`anova_from_summary`, Tukey–Kramer as `tukey_from_summary`, the Type III mixed ANOVA
from difference scores as `stats._mixed_type3`), in the same order, giving the records
that the evidence and verdicts read (``metric``, ``measure``, ``test``, ``effect``,
``session``, ``a``, ``b``, ``p``, ``ci`` …). Tukey p-values are computed at the end of a
study, for all its pairs at once (`hcsf_analysis.power.tukey`). The pieces' values come
from the same arrays (`pair_values`). The evidence (TOST, Holm) and the verdict rules are
the report's own functions. A study this path does not mirror (a repeated trajectory
measure without a usable session pair, which the report tests in one session: see
``procedure._assisted_only``; or a Type II mixed ANOVA) raises `NotMirrored`, and the
caller runs the report's path on its frames. tests/analysis/power/test_fast.py holds
the verdicts equal to the report path's, study by study.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations
from typing import TYPE_CHECKING, Any

import numpy as np

from hcsf_analysis.hypotheses import PairValues
from hcsf_analysis.labels import CORE_METRICS, FILTER_METRICS
from hcsf_analysis.power.tukey import studentized_range_sf
from hcsf_analysis.procedure import (
    RECORD_KEYS,
    TRAJECTORY_REPEATED,
    TRAJECTORY_SINGLE,
    ProcedureConfig,
)
from hcsf_analysis.summary_stats import _q_crit, _ss_within, anova_from_summary, f_sf

if TYPE_CHECKING:  # simulate.py imports this module
    from hcsf_analysis.power.simulate import SimulatedStudy

__all__ = ["NotMirrored", "fast_records", "pair_values"]

_REPEATED = {m.measure for m in TRAJECTORY_REPEATED}


class NotMirrored(Exception):
    """A study whose analysis this path does not mirror (the report's path runs it)."""


def _record(**fields: Any) -> dict[str, Any]:
    rec = dict.fromkeys(RECORD_KEYS)
    rec.update(fields)
    return rec


def _summaries(
    y: np.ndarray, g: np.ndarray, levels: Sequence[int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each level's mean, SD (n − 1; NaN for one value) and n; ``g`` holds level numbers."""
    size = int(g.max()) + 1 if len(g) else 0
    count = np.bincount(g, minlength=size).astype("float64")
    mean = np.bincount(g, weights=y, minlength=size) / np.where(count > 0, count, 1.0)
    ss = np.bincount(g, weights=(y - mean[g]) ** 2, minlength=size)
    with np.errstate(invalid="ignore", divide="ignore"):
        sd = np.where(count > 1, np.sqrt(ss / (count - 1)), np.nan)
    at = list(levels)
    return mean[at], sd[at], count[at]


def _present(g: np.ndarray) -> list[int]:
    """The levels with values, in number order (the codes sorted, as pandas groups)."""
    return np.flatnonzero(np.bincount(g)).tolist() if len(g) else []


def _anova(y: np.ndarray, g: np.ndarray) -> dict[str, float]:
    """`stats.one_way_anova` of values without NaN (levels sorted, as pandas groups)."""
    return anova_from_summary(*_summaries(y, g, _present(g)))


def _usable(y: np.ndarray, g: np.ndarray) -> bool:
    """At least two groups and one residual degree of freedom (`procedure._usable`)."""
    k = len(_present(g))
    return k >= 2 and len(y) - k >= 1


def _effect(ss: float, df1: int, ss_err: float, df2: int) -> float:
    """The p of an effect of the mixed ANOVA (`stats._effect`; NaN when it has none)."""
    if df1 >= 1 and df2 >= 1 and ss_err > 0:
        return f_sf((ss / df1) / (ss_err / df2), df1, df2)
    return np.nan


class _Study:
    """One study's records in the making, its Tukey pairs waiting for their p."""

    def __init__(self, cfg: ProcedureConfig, groups: np.ndarray, order: Sequence[str]) -> None:
        self.cfg, self.codes = cfg, sorted(set(groups.tolist()))
        self.levels = np.searchsorted(self.codes, groups)  # each participant's level number
        self.order = [self.codes.index(c) for c in order if c in self.codes]
        self.records: list[dict[str, Any]] = []
        self.pending: list[tuple[dict[str, Any], float, int, int]] = []

    def tukey(
        self, y: np.ndarray, g: np.ndarray, metric: str, measure: str, session: int | None
    ) -> None:
        """Tukey–Kramer pairs in protocol order, as `summary_stats.tukey_from_summary`."""
        present = _present(g)
        levels = [c for c in self.order if c in present]
        levels += [c for c in present if c not in levels]
        m, s, n = _summaries(y, g, levels)
        k = len(levels)
        df = int(n.sum()) - k
        mse = _ss_within(s, n) / df if df > 0 else np.nan
        for i, j in combinations(range(k), 2):
            diff = m[i] - m[j]
            se = np.sqrt(mse * (1.0 / n[i] + 1.0 / n[j]))
            q = abs(diff) / se * np.sqrt(2.0) if se > 0 else (np.inf if diff else np.nan)
            half = _q_crit(k, df) * se / np.sqrt(2.0) if df > 0 else np.nan
            rec = _record(
                metric=metric,
                measure=measure,
                test="tukey",
                session=session,
                a=self.codes[levels[i]],
                b=self.codes[levels[j]],
                df2=df,
                diff=float(diff),
                ci=[float(diff - half), float(diff + half)],
            )
            self.records.append(rec)
            self.pending.append((rec, float(q), k, df))

    def anova_then_tukey(
        self, y: np.ndarray, g: np.ndarray, metric: str, measure: str, session: int | None
    ) -> None:
        """`procedure._anova_then_tukey`."""
        if not _usable(y, g):
            return
        r = _anova(y, g)
        self.records.append(
            _record(metric=metric, measure=measure, test="anova", session=session, p=float(r["p"]))
        )
        if r["p"] < self.cfg.level:
            self.tukey(y, g, metric, measure, session)

    def repeated(
        self, y1: np.ndarray, y2: np.ndarray, g: np.ndarray, metric: str, measure: str
    ) -> bool:
        """`procedure.repeated_tests` on complete participants (False: not usable)."""
        s1, s2 = self.cfg.sessions
        if not _usable(y2, g):
            return False
        d, mean = y2 - y1, (y1 + y2) / 2.0
        a_m, a_d = _anova(mean, g), _anova(d, g)
        k, n = a_d["df1"] + 1, a_d["n"]
        ss_err_w = a_d["ss_within"] / 2.0
        means, _, sizes = _summaries(d, g, _present(g))
        unweighted = float(means.mean())
        ss_session = unweighted**2 / (float((1.0 / sizes).sum()) / k**2) / 2.0
        effects = (
            ("group", _effect(2.0 * a_m["ss_between"], k - 1, 2.0 * a_m["ss_within"], n - k)),
            ("session", _effect(ss_session, 1, ss_err_w, n - k)),
            ("interaction", _effect(a_d["ss_between"] / 2.0, k - 1, ss_err_w, n - k)),
        )
        for effect, p in effects:
            self.records.append(
                _record(metric=metric, measure=measure, test="mixed_anova", effect=effect, p=p)
            )
        if effects[2][1] < self.cfg.level:
            for session, y in ((s1, y1), (s2, y2)):
                r = _anova(y, g)
                self.records.append(
                    _record(
                        metric=metric, measure=measure, test="sme", session=session, p=float(r["p"])
                    )
                )
                if r["p"] < self.cfg.level:
                    self.tukey(y, g, metric, measure, session)
        self.anova_then_tukey(d, g, metric, f"{measure}_change", None)
        return True

    def finish(self) -> list[dict[str, Any]]:
        """The records, every Tukey p computed: one quadrature per (k, df) of the study."""
        designs = {(k, df) for _, _, k, df in self.pending}
        for k, df in designs:
            mine = [(rec, q) for rec, q, kk, dd in self.pending if (kk, dd) == (k, df)]
            qs = np.array([q for _, q in mine])
            finite = np.isfinite(qs)
            ps = np.full(len(qs), np.nan)
            if df > 0 and finite.any():
                ps[finite] = studentized_range_sf(qs[finite], k, df)
            ps[qs == np.inf] = 0.0
            for (rec, _), p in zip(mine, ps, strict=True):
                rec["p"] = float(p)
        return self.records


def _column(study: SimulatedStudy, key: str, session: int) -> np.ndarray:
    sessions, values = study.values[key]
    if session not in sessions:
        return np.full(len(study.groups), np.nan)
    return values[:, sessions.index(session)]


def _scope_mask(study: SimulatedStudy, key: str, scope: dict[str, Sequence[str]]) -> np.ndarray:
    if key not in scope:
        return np.ones(len(study.groups), dtype=bool)
    return np.isin(study.groups, list(scope[key]))


def _complete(
    run: _Study, study: SimulatedStudy, key: str, mask: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sessions 1 and 2 of the participants with both, and their level numbers."""
    s1, s2 = run.cfg.sessions
    y1, y2 = _column(study, key, s1), _column(study, key, s2)
    keep = mask & ~np.isnan(y1) & ~np.isnan(y2)
    return y1[keep], y2[keep], run.levels[keep]


def _single(
    run: _Study, study: SimulatedStudy, key: str, metric: str, measure: str, mask: np.ndarray
) -> None:
    session = run.cfg.assisted_session
    y = _column(study, key, session)
    keep = mask & ~np.isnan(y)
    run.anova_then_tukey(y[keep], run.levels[keep], metric, measure, session)


def _has_values(study: SimulatedStudy, key: str) -> bool:
    return key in study.values and bool(np.isfinite(study.values[key][1]).any())


def fast_records(
    study: SimulatedStudy,
    cfg: ProcedureConfig,
    order: Sequence[str],
    scope: dict[str, Sequence[str]],
) -> list[dict[str, Any]]:
    """The records `run_procedure` gives this study's frames (with ``cfg``, no reliance
    check, no count models), in its order; `NotMirrored` where this path does not mirror."""
    if cfg.ss_type != 3 or cfg.reliance_sessions is not None or cfg.count_models:
        raise NotMirrored("only the Type III procedure without reliance check or counts")
    run = _Study(cfg, study.groups, order)
    for m in TRAJECTORY_REPEATED:
        if not _has_values(study, m.measure):
            continue
        y1, y2, g = _complete(run, study, m.measure, _scope_mask(study, m.measure, scope))
        if not run.repeated(y1, y2, g, m.metric, m.measure):
            raise NotMirrored(f"{m.measure}: no usable sessions {cfg.sessions}")
    for m in TRAJECTORY_SINGLE:
        if _has_values(study, m.measure):
            mask = _scope_mask(study, m.measure, scope)
            _single(run, study, m.measure, m.metric, m.measure, mask)
    for metric in (*CORE_METRICS, *FILTER_METRICS):
        if metric not in study.values:
            continue
        mask = _scope_mask(study, metric, scope)
        if metric in CORE_METRICS:
            run.repeated(*_complete(run, study, metric, mask), metric, "likert")
        else:
            _single(run, study, metric, metric, "likert", mask)
    return run.finish()


def pair_values(study: SimulatedStudy, cfg: ProcedureConfig) -> PairValues:
    """The `hypotheses.PairValues` of a study: `piece_values` of each group, from its arrays."""
    empty = np.array([], dtype="float64")

    def values(
        metric: str, measure: str, subject: str, other: str
    ) -> tuple[np.ndarray, np.ndarray]:
        base = measure.removesuffix("_change")
        key = metric if base == "likert" else base
        if key not in study.values:
            return empty, empty
        repeated = base in _REPEATED or (base == "likert" and metric in CORE_METRICS)
        if repeated:
            y1, y2 = _column(study, key, cfg.sessions[0]), _column(study, key, cfg.sessions[1])
            v = y2 - y1 if measure.endswith("_change") else np.where(np.isnan(y1), np.nan, y2)
        else:
            v = _column(study, key, cfg.assisted_session)
        ok = ~np.isnan(v)
        return v[ok & (study.groups == subject)], v[ok & (study.groups == other)]

    return values

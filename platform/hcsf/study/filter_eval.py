"""The simulated trajectory study: every filter condition against synthetic drivers of each skill.

`simulate_filters` drives the paper's session 2 (synthetic drivers of skill 1-5, one
opponent, each condition's filter) and `gamma_sweep` the paper's ablation (the overtaking
policy through HCSF at γ = 0, 0.1, ..., 0.9), pooled per condition × skill: incident counts
over minutes driven, step measures over steps.

The per-step measures (I.M., I.D., jerk, proximity: the paper's section VI-B definitions)
have one implementation, the analysis package's ``hcsf_analysis.metrics.step_measures``.
The platform does not import the analysis package, so the caller hands it in as
``measures`` (the composition root, hcsf.cli, does); the checks of the tables against the
paper and their report are the analysis package's too (``hcsf_analysis.filter_report``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
import pandas as pd

from hcsf.protocol import ASSIGNED, Protocol
from hcsf.safety.filters import SafetyFilter, make_filter
from hcsf.safety.monitor import SafetyMonitor
from hcsf.sim.core import CoreConfig, racing_line
from hcsf.sim.drivers import OvertakingDriver, SyntheticDriver
from hcsf.sim.people import PeopleMix, make_novice
from hcsf.sim.track import Track
from hcsf.study.conditions import filter_for, filter_params
from hcsf.study.simulated_drive import DriveRecord, drive
from hcsf.study.warning_windows import (
    WARNING_COLUMNS,
    Alarm,
    alarms_of,
    warning_table,
    watched_cars,
)

FILTER_COLUMNS = (
    "condition",
    "skill",
    "minutes",
    "failures_per_min",
    "out_of_track_per_min",
    "collisions_per_min_near_opponent",
    "intervention_rate",
    "im_mean",
    "id_mean",
    "jerk_mean",
)
#: Written after FILTER_COLUMNS: the filter's decision latency in the closed loop, and how
#: early it acted before the failures it did not prevent (`warning_times`).
FILTER_EXTRA_COLUMNS = (
    "latency_median_ms",
    "latency_p99_ms",
    "failures_warned",
    "warning_median_s",
)
#: How far back before a failure `warning_times` looks for the filter's first intervention (s).
WARNING_WINDOW_S = 5.0
SWEEP_COLUMNS = ("gamma", "im_mean", "id_mean", "jerk_mean", "combined")
#: The paper's γ ablation grid.
PAPER_GAMMAS = tuple(round(0.1 * k, 1) for k in range(10))

FilterFactory = Callable[[], SafetyFilter]
Progress = Callable[[str], None]
StepMeasures = Callable[[pd.DataFrame, pd.DataFrame], pd.DataFrame]
"""(steps, events) in the export format's columns → one row per step with ``participant``,
``dt``, ``im``, ``id``, ``jerk``, ``near`` and ``intervened`` (``hcsf_analysis.metrics.step_measures``)."""


@dataclass(frozen=True)
class Car:
    """One simulated driver's run: its code in the records and what it stands for."""

    participant: str
    condition: str
    skill: int | None = None
    gamma: float | None = None


def assisted_minutes(protocol: Protocol) -> float:
    """How long the protocol's first session with the assigned filter lasts (the paper's
    session 2): the default minutes per simulated driver."""
    return next(s.duration_min for s in protocol.sessions if s.condition == ASSIGNED)


def protocol_filters(protocol: Protocol, monitor: SafetyMonitor) -> dict[str, FilterFactory]:
    """A factory of each protocol condition's filter, by code in the protocol's order: what
    `simulate_filters` compares."""
    return {c.code: partial(filter_for, c, monitor) for c in protocol.conditions}


def protocol_hcsf_at(protocol: Protocol, monitor: SafetyMonitor) -> Callable[[float], SafetyFilter]:
    """HCSF at a given γ, its other parameters (candidates) from the protocol's first HCSF
    condition, or the filter's defaults when it has none: what `gamma_sweep` sweeps."""
    hcsf = next((c for c in protocol.conditions if c.filter == "hcsf"), None)
    base = filter_params(hcsf) if hcsf is not None else {}
    return lambda gamma: make_filter("hcsf", monitor, {**base, "gamma": gamma})


def _measures(record: DriveRecord, measures: StepMeasures) -> pd.DataFrame:
    """Per-step I.M., I.D., jerk and proximity of `record`, sorted as the export is."""
    steps = record.steps.assign(participant=record.steps["participant"].astype("category"))
    steps["participant"] = steps["participant"].cat.reorder_categories(
        sorted(steps["participant"].cat.categories)
    )
    steps = steps.sort_values(["participant", "session", "step"], kind="stable")
    return measures(steps.reset_index(drop=True), record.events)


def pooled_metrics(
    record: DriveRecord, cars: Sequence[Car], by: Sequence[str], *, measures: StepMeasures
) -> pd.DataFrame:
    """Metrics pooled over the cars sharing the ``by`` attributes of `Car`.

    Rates divide incident counts by the minutes driven (collisions: by the minutes spent
    within 3 m of the opponent, NaN when never that close); I.M., intervention rate and
    jerk are means over all steps; ``id_mean`` over intervened steps, ``id_mean_all`` over
    all steps.
    """
    keys = pd.DataFrame(
        [{"participant": c.participant, **{k: getattr(c, k) for k in by}} for c in cars]
    )
    m = _measures(record, measures)
    m["participant"] = m["participant"].astype(str)
    m = m.merge(keys, on="participant", how="left")
    m["id_int"] = m["id"].where(m["intervened"])
    m["near_min"] = m["dt"].where(m["near"], 0.0) / 60.0
    m["intervened_f"] = m["intervened"].astype("float64")
    steps = m.groupby(list(by), sort=True).agg(
        steps=("im", "size"),
        minutes_within=("near_min", "sum"),
        intervention_rate=("intervened_f", "mean"),
        im_mean=("im", "mean"),
        id_mean=("id_int", "mean"),
        id_mean_all=("id", "mean"),
        jerk_mean=("jerk", "mean"),
    )
    latency = record.steps[["participant", "latency_ms"]].merge(keys, on="participant")
    by_latency = latency.groupby(list(by), sort=True)["latency_ms"]
    steps["latency_median_ms"] = by_latency.median()
    steps["latency_p99_ms"] = by_latency.quantile(0.99)
    ev = record.events.merge(keys, on="participant", how="inner")
    counts = ev.groupby([*by, "kind"]).size().unstack("kind")
    counts = counts.reindex(index=steps.index, columns=["out_of_track", "collision"]).fillna(0.0)
    drivers = keys.groupby(list(by)).size().reindex(steps.index)
    out = steps.join(counts)
    out["minutes"] = drivers * record.seconds / 60.0
    out["failures_per_min"] = (out["out_of_track"] + out["collision"]) / out["minutes"]
    out["out_of_track_per_min"] = out["out_of_track"] / out["minutes"]
    within = out["minutes_within"].where(out["minutes_within"] > 0)
    out["collisions_per_min_near_opponent"] = out["collision"] / within
    warn = warning_times(record).merge(keys, on="participant", how="inner")
    by_warning = warn.groupby(list(by), sort=True)
    out["failures_warned"] = by_warning["warned"].mean().reindex(out.index)
    out["warning_median_s"] = by_warning["warning_s"].median().reindex(out.index)
    return out.reset_index()


def warning_times(record: DriveRecord, window_s: float = WARNING_WINDOW_S) -> pd.DataFrame:
    """For each failure: how long before it the filter first intervened (0 s: it never did).

    The look-back covers ``window_s`` seconds before the failure, and never reaches past the
    car's previous reset. A filter that catches a failure at all but only in its last few
    ticks shows a short warning; one row per failure (``participant, t, warned, warning_s``).
    """
    failures = record.events[record.events["kind"].isin(["out_of_track", "collision"])]
    resets = record.events[record.events["kind"] == "reset"]
    rows = []
    for code, steps in record.steps.groupby("participant", sort=False):
        t_fail = failures.loc[failures["participant"] == code, "t"].to_numpy()
        if not t_fail.size:
            continue
        t_reset = np.sort(resets.loc[resets["participant"] == code, "t"].to_numpy())
        t_step = steps["t"].to_numpy()
        acted = steps["intervened"].to_numpy(bool)
        for tf in t_fail:
            before = t_reset[t_reset < tf]
            start = max(tf - window_s, before[-1] if before.size else -np.inf)
            hit = np.flatnonzero(acted & (t_step >= start) & (t_step < tf))
            lead = float(tf - t_step[hit[0]]) if hit.size else 0.0
            rows.append((code, float(tf), bool(hit.size), lead))
    return pd.DataFrame(rows, columns=["participant", "t", "warned", "warning_s"]).astype(
        {"participant": object, "t": float, "warned": bool, "warning_s": float}
    )


@dataclass
class FilterRun:
    """What `simulate_filters` produced: ``filters.csv`` and ``warnings.csv``."""

    table: pd.DataFrame
    warnings: pd.DataFrame


def simulate_filters(
    track: Track,
    conditions: dict[str, FilterFactory],
    *,
    measures: StepMeasures,
    skills: Iterable[int] = (1, 2, 3, 4, 5),
    minutes: float = 10.0,
    drivers: int = 2,
    seed: int = 0,
    session_index: int = 1,
    progress: Progress | None = None,
    novices: str = "synthetic",
    mixes: Mapping[int, PeopleMix] | None = None,
) -> FilterRun:
    """``filters.csv``: one row per condition × skill (`FILTER_COLUMNS`, `FILTER_EXTRA_COLUMNS`),
    and ``warnings.csv`` (`hcsf.study.warning_windows`): on the drives of the unassisted
    conditions (the monitor watching), how early each monitor-based condition's rule fires
    before the failures.

    For each skill level one batched race holds ``drivers`` synthetic drivers per
    condition, each behind its own filter, for ``minutes``. ``session_index`` is the
    drivers' 0-based session (1: the paper's second session, a little practice behind them).
    The design is paired: driver k of every condition is the same synthetic person (the
    same random draws) starting behind an opponent at the same gap, so conditions differ
    only by their filter and what it makes of the drive. ``novices`` picks the driver family
    (`hcsf.sim.people.NOVICE_FAMILIES`: today's ``synthetic`` slips, or ``people`` whose
    errors build over seconds, by the skill's mix in ``mixes``).
    """
    if drivers < 1:
        raise ValueError("drivers must be >= 1")
    line = racing_line(track, CoreConfig().ego, CoreConfig().line_grip)
    rows, warnings = [], []
    alarms: dict[str, Alarm] | None = None
    for skill in skills:
        cars = [
            Car(f"{code}-skill{skill}-d{k}", code, skill=skill)
            for code in conditions
            for k in range(drivers)
        ]
        filters = [conditions[c.condition]() for c in cars]
        persona = [k for _ in conditions for k in range(drivers)]
        driver = make_novice(
            novices,
            line,
            skill,
            mixes,
            n_cars=len(cars),
            session=session_index,
            seed=seed * 101 + skill,
            personas=persona,
        )
        lo, hi = CoreConfig().opponent_start_gap
        gaps = np.random.default_rng([seed, skill]).uniform(lo, hi, drivers)[persona]
        record = drive(
            track,
            driver,
            filters,
            [c.participant for c in cars],
            minutes * 60.0,
            seed=seed + skill,
            opponent_gap=gaps,
        )
        rows.append(pooled_metrics(record, cars, ("condition", "skill"), measures=measures))
        if alarms is None:
            alarms = alarms_of({c.condition: f for c, f in zip(cars, filters, strict=True)})
        codes = [c.participant for c in cars]
        watched = watched_cars(codes, [c.condition for c in cars], filters)
        if watched:
            warnings.append(
                warning_table(record.steps, record.events, record.seconds, watched, alarms, skill)
            )
        if progress is not None:
            progress(f"skill {skill}: {len(cars)} drivers, {minutes:g} min each")
    table = pd.concat(rows, ignore_index=True)
    order = {code: i for i, code in enumerate(conditions)}
    table = table.sort_values(
        ["condition", "skill"], key=lambda s: s.map(order) if s.name == "condition" else s
    )
    table = table[[*FILTER_COLUMNS, *FILTER_EXTRA_COLUMNS]].reset_index(drop=True)
    empty = pd.DataFrame(columns=list(WARNING_COLUMNS))
    warned = pd.concat(warnings, ignore_index=True) if warnings else empty
    return FilterRun(table, warned)


def combined_metric(
    table: pd.DataFrame, columns: Sequence[str] = ("im_mean", "id_mean", "jerk_mean")
) -> pd.Series:
    """Each column min–max normalised to [0, 1] over the rows, summed with equal weights."""
    values = table[list(columns)]
    span = (values.max() - values.min()).replace(0.0, 1.0)
    return ((values - values.min()) / span).sum(axis=1)


def gamma_sweep(
    track: Track,
    hcsf_at: Callable[[float], SafetyFilter],
    *,
    measures: StepMeasures,
    gammas: Sequence[float] = PAPER_GAMMAS,
    minutes: float = 10.0,
    seed: int = 0,
    skill: int | None = None,
    drivers: int = 1,
    novices: str = "synthetic",
    mixes: Mapping[int, PeopleMix] | None = None,
) -> pd.DataFrame:
    """``gamma_sweep.csv``: a driver drives ``minutes`` through HCSF at each γ.

    The driver is the overtaking policy (the paper's ablation) or, with ``skill``, ``drivers``
    synthetic people of that skill, each driving one car at every γ (the same person:
    `SyntheticDriver`'s ``personas``). All cars run side by side in one batched race, each
    opponent starting 60 m ahead: where no filter intervenes the cars of one driver drive
    identically, so the rows differ only by what γ changes. I.D. here is the mean over all
    steps (as ``ablation.csv`` of the export format defines it). Extra columns:
    ``intervention_rate``, ``failures_per_min``, ``minutes`` (driven at that γ, all drivers).
    ``novices`` and ``mixes`` pick the synthetic people's family as in `simulate_filters`.
    """
    line = racing_line(track, CoreConfig().ego, CoreConfig().line_grip)
    people = 1 if skill is None else drivers
    cars = [
        Car(f"hcsf-gamma{g:g}" + (f"-d{k}" if people > 1 else ""), "hcsf", skill, float(g))
        for k in range(people)
        for g in gammas
    ]
    filters = [hcsf_at(float(c.gamma)) for c in cars]  # type: ignore[arg-type]
    if skill is None:
        driver: OvertakingDriver | SyntheticDriver = OvertakingDriver(line)
    else:
        driver = make_novice(
            novices,
            line,
            skill,
            mixes,
            n_cars=len(cars),
            session=1,
            seed=seed,
            personas=np.repeat(np.arange(people), len(gammas)).tolist(),
        )
    codes = [c.participant for c in cars]
    record = drive(track, driver, filters, codes, minutes * 60.0, seed=seed, opponent_gap=60.0)
    table = (
        pooled_metrics(record, cars, ("gamma",), measures=measures)
        .sort_values("gamma")
        .reset_index(drop=True)
    )
    table["id_mean"] = table["id_mean_all"]
    table["combined"] = combined_metric(table)
    extra = ["intervention_rate", "failures_per_min", "minutes"]
    return table[[*SWEEP_COLUMNS, *extra]]

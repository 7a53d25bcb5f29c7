"""The paper's metrics (section VI-B) computed from validated export frames.

Per step: input modification I.M. = ||u_human − u||₂, input difference
I.D. = ||u_t − u_{t−1}||₂² and jerk ||d³p/dt³||₂. Per participant and session:
incident rates, means of the step measures, intervention frequency, final lap time.
Per participant, session and metric: the Likert score. Everything is vectorised over
the (possibly millions of) steps; Python loops run over sessions or events at most.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.signal import savgol_coeffs

from hcsf_analysis.load import StudyData

__all__ = [
    "MetricConfig",
    "likert_items",
    "likert_scores",
    "session_metrics",
    "step_measures",
]

APPLIED = ("steer", "throttle", "brake")
HUMAN = ("human_steer", "human_throttle", "human_brake")


@dataclass(frozen=True)
class MetricConfig:
    """Settings of the metric definitions (defaults follow the paper where it says).

    Attributes
    ----------
    proximity_m : float
        Collisions are normalised by the time spent within this distance of the
        opponent (paper: 3 m).
    jerk_window : int
        Samples in the Savitzky–Golay window used for d³p/dt³ (15 ≈ 0.5 s at 30 Hz).
    jerk_polyorder : int
        Order of the local polynomial (≥ 3, the derivative order).
    teleport_m : float
        A jump between consecutive ticks longer than this starts a new jerk segment
        (resets put the car back on the reference path).
    gap_factor : float
        A time step longer than this many median steps starts a new segment (a pause).
    assisted_session : int
        The session in which the assigned filter is active (paper: 2).
    """

    proximity_m: float = 3.0
    jerk_window: int = 15
    jerk_polyorder: int = 3
    teleport_m: float = 5.0
    gap_factor: float = 3.0
    assisted_session: int = 2


def _session_ids(steps: pd.DataFrame) -> np.ndarray:
    """0-based id of each step's (participant, session) run; steps are sorted by load_export."""
    p = steps["participant"].cat.codes.to_numpy() if len(steps) else np.zeros(0, int)
    s = steps["session"].to_numpy()
    new = np.ones(len(steps), dtype=bool)
    new[1:] = (p[1:] != p[:-1]) | (s[1:] != s[:-1])
    return np.cumsum(new) - 1


def _forward_dt(t: np.ndarray, sid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-step duration (t_{i+1} − t_i, the last tick of a session takes the median) and
    each session's median tick length."""
    dt = np.full(len(t), np.nan)
    same = sid[1:] == sid[:-1]
    dt[:-1][same] = (t[1:] - t[:-1])[same]
    median = pd.Series(dt).groupby(sid).transform("median").to_numpy()
    dt = np.where(np.isnan(dt), median, dt)
    return dt, median


def _reset_breaks(steps: pd.DataFrame, events: pd.DataFrame, sid: np.ndarray) -> np.ndarray:
    """True at the first step at or after each reset/failure event of its session."""
    out = np.zeros(len(steps), dtype=bool)
    resets = events[events["kind"].isin(["reset", "out_of_track", "collision"])]
    if resets.empty or steps.empty:
        return out
    first = np.flatnonzero(np.r_[True, sid[1:] != sid[:-1]])
    keys = pd.DataFrame(
        {
            "participant": steps["participant"].to_numpy()[first].astype(str),
            "session": steps["session"].to_numpy()[first],
            "sid": sid[first],
        }
    )
    ev = resets.merge(keys, on=["participant", "session"], how="inner")
    if ev.empty:
        return out
    t = steps["t"].to_numpy()
    span = float(np.nanmax(t)) + 1.0
    step_key = sid * span + t
    event_key = ev["sid"].to_numpy() * span + ev["t"].to_numpy()
    idx = np.searchsorted(step_key, event_key, side="left")
    ok = idx < len(steps)
    ok[ok] &= sid[idx[ok]] == ev["sid"].to_numpy()[ok]
    out[idx[ok]] = True
    return out


def _jerk(steps: pd.DataFrame, events: pd.DataFrame, sid: np.ndarray, cfg: MetricConfig):
    """||d³p/dt³|| by a Savitzky–Golay derivative filter within continuous segments.

    A segment breaks at a new session, a missing tick, a reset (or failure) event, a
    jump longer than ``teleport_m`` or a pause longer than ``gap_factor`` median ticks.
    Steps whose window crosses a break (or a segment end) get NaN.
    """
    n = len(steps)
    if n < cfg.jerk_window:
        return np.full(n, np.nan)
    pos = steps[["x", "y", "z"]].to_numpy(dtype="float64")
    t = steps["t"].to_numpy(dtype="float64")
    step = steps["step"].to_numpy()
    dt_fwd, dt_med = _forward_dt(t, sid)
    brk = np.ones(n, dtype=bool)
    jump = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    brk[1:] = (
        (sid[1:] != sid[:-1])
        | (step[1:] != step[:-1] + 1)
        | (jump > cfg.teleport_m)
        | (dt_fwd[:-1] > cfg.gap_factor * dt_med[:-1])
    )
    brk |= _reset_breaks(steps, events, sid)
    seg = np.cumsum(brk)
    half = cfg.jerk_window // 2
    coeffs = savgol_coeffs(cfg.jerk_window, cfg.jerk_polyorder, deriv=3, delta=1.0, use="conv")
    d3 = np.stack([np.convolve(pos[:, k], coeffs, mode="same") for k in range(3)], axis=1)
    valid = np.zeros(n, dtype=bool)
    if n > 2 * half:
        valid[half : n - half] = seg[: n - 2 * half] == seg[2 * half :]
    with np.errstate(invalid="ignore", divide="ignore"):
        jerk = np.linalg.norm(d3, axis=1) / dt_med**3
    return np.where(valid, jerk, np.nan)


def step_measures(
    steps: pd.DataFrame, events: pd.DataFrame, cfg: MetricConfig | None = None
) -> pd.DataFrame:
    """Per-step I.M., I.D., jerk, seconds of the tick and whether within proximity.

    Parameters
    ----------
    steps : DataFrame
        ``StudyData.steps`` (sorted by participant, session, step).
    events : DataFrame
        ``StudyData.events``; resets split the jerk segments.
    cfg : MetricConfig, optional

    Returns
    -------
    DataFrame
        participant, session, intervened, im, id (NaN at a session's first tick or
        after a missing tick), jerk (NaN near segment breaks), dt, near.
    """
    cfg = cfg or MetricConfig()
    sid = _session_ids(steps)
    human = steps[list(HUMAN)].to_numpy(dtype="float64")
    applied = steps[list(APPLIED)].to_numpy(dtype="float64")
    im = np.sqrt(((human - applied) ** 2).sum(axis=1))
    idd = np.full(len(steps), np.nan)
    if len(steps) > 1:
        step = steps["step"].to_numpy()
        cont = (sid[1:] == sid[:-1]) & (step[1:] == step[:-1] + 1)
        sq = ((applied[1:] - applied[:-1]) ** 2).sum(axis=1)
        idd[1:] = np.where(cont, sq, np.nan)
    dt, _ = _forward_dt(steps["t"].to_numpy(dtype="float64"), sid)
    dist = steps["opponent_distance"].to_numpy(dtype="float64")
    return pd.DataFrame(
        {
            "participant": steps["participant"],
            "session": steps["session"].to_numpy(),
            "intervened": steps["intervened"].to_numpy(),
            "im": im,
            "id": idd,
            "jerk": _jerk(steps, events, sid, cfg),
            "dt": dt,
            "near": np.nan_to_num(dist, nan=np.inf) < cfg.proximity_m,
        }
    )


def _step_summary(measures: pd.DataFrame) -> pd.DataFrame:
    """Per participant-session means of the step measures and minutes within proximity."""
    m = measures.assign(
        id_int=measures["id"].where(measures["intervened"]),
        jerk_int=measures["jerk"].where(measures["intervened"]),
        near_s=measures["dt"].where(measures["near"], 0.0),
        intervened_f=measures["intervened"].astype("float64"),
    )
    g = m.groupby(["participant", "session"], observed=True, sort=True)
    out = g.agg(
        im_mean=("im", "mean"),
        intervention_frequency=("intervened_f", "mean"),
        id_mean=("id", "mean"),
        id_mean_intervened=("id_int", "mean"),
        jerk_mean=("jerk", "mean"),
        jerk_mean_intervened=("jerk_int", "mean"),
        minutes_within=("near_s", "sum"),
        steps=("im", "size"),
    ).reset_index()
    out["participant"] = out["participant"].astype(str)
    out["minutes_within"] = out["minutes_within"] / 60.0
    return out


def _event_summary(events: pd.DataFrame, base: pd.DataFrame) -> pd.DataFrame:
    """Failure counts and final lap time per participant-session (0 counts when none)."""
    counts = (
        events[events["kind"].isin(["out_of_track", "collision"])]
        .groupby(["participant", "session", "kind"])
        .size()
        .unstack("kind")
        .reindex(columns=["out_of_track", "collision"])
    )
    laps = events[(events["kind"] == "lap") & events["value"].notna()].sort_values("t")
    final = laps.groupby(["participant", "session"])["value"].last().rename("final_lap_time")
    out = base[["participant", "session"]].merge(
        counts.reset_index(), on=["participant", "session"], how="left"
    )
    out = out.merge(final.reset_index(), on=["participant", "session"], how="left")
    out[["out_of_track", "collision"]] = out[["out_of_track", "collision"]].fillna(0.0)
    return out


def session_metrics(
    data: StudyData,
    measures: pd.DataFrame | None = None,
    cfg: MetricConfig | None = None,
    notes: list[str] | None = None,
) -> pd.DataFrame:
    """One row per participant and completed session with every trajectory metric.

    Rates are per minute: out-of-track incidents and failures (out-of-track +
    collision) per minute of session (``duration_s``), collisions per minute spent
    within ``proximity_m`` of the opponent (NaN when that time is zero).

    Parameters
    ----------
    data : StudyData
    measures : DataFrame, optional
        Output of `step_measures` (computed when omitted).
    cfg : MetricConfig, optional
    notes : list of str, optional
        Receives a line for every skipped part (missing files, excluded sessions).

    Returns
    -------
    DataFrame
        participant, session, group, condition, minutes, out_of_track_per_min,
        collisions_per_min_near_opponent, failures_per_min, minutes_within, im_mean,
        intervention_frequency, id_mean, id_mean_intervened, jerk_mean,
        jerk_mean_intervened, final_lap_time (NaN where the export lacks the data).
    """
    cfg = cfg or MetricConfig()
    notes = notes if notes is not None else []
    sessions = data.sessions
    if sessions.empty:
        notes.append("No sessions.csv: no per-session metrics.")
        return pd.DataFrame()
    done = sessions[sessions["status"] == "completed"]
    if len(done) < len(sessions):
        dropped = sessions[sessions["status"] != "completed"]
        listed = ", ".join(
            f"{p} s{s} ({st})"
            for p, s, st in dropped[["participant", "session", "status"]].itertuples(index=False)
        )
        notes.append(f"Excluded {len(dropped)} session(s) not completed: {listed}.")
    base = done[["participant", "session", "condition", "duration_s"]].copy()
    base = base.merge(data.participants[["participant", "group"]], on="participant", how="left")
    base["minutes"] = base["duration_s"] / 60.0
    minutes = base["minutes"].where(base["minutes"] > 0)
    ev = _event_summary(data.events, base)
    base = base.merge(ev, on=["participant", "session"], how="left")
    has_events = data.has("events.csv")
    if not has_events:
        notes.append("No events.csv: incident rates and lap times are skipped.")
    base["out_of_track_per_min"] = base["out_of_track"] / minutes if has_events else np.nan
    base["failures_per_min"] = (
        (base["out_of_track"] + base["collision"]) / minutes if has_events else np.nan
    )
    if data.steps.empty:
        notes.append(
            "No steps: I.M., I.D., jerk, intervention frequency and collisions per "
            "minute near the opponent are skipped."
        )
        for col in (
            "im_mean",
            "intervention_frequency",
            "id_mean",
            "id_mean_intervened",
            "jerk_mean",
            "jerk_mean_intervened",
            "minutes_within",
            "collisions_per_min_near_opponent",
        ):
            base[col] = np.nan
    else:
        measures = measures if measures is not None else step_measures(data.steps, data.events, cfg)
        base = base.merge(_step_summary(measures), on=["participant", "session"], how="left")
        within = base["minutes_within"].where(base["minutes_within"] > 0)
        base["collisions_per_min_near_opponent"] = (
            base["collision"] / within if has_events else np.nan
        )
        no_steps = int(base["steps"].isna().sum())
        if no_steps:
            notes.append(f"{no_steps} session(s) have no steps: their step metrics are missing.")
        no_time = int((base["minutes_within"] == 0).sum())
        if no_time:
            notes.append(
                f"{no_time} session(s) never came within {cfg.proximity_m:g} m of the "
                "opponent: collisions per minute near the opponent is undefined there."
            )
    if not has_events:
        base["final_lap_time"] = np.nan
    return (
        base.drop(columns=["duration_s"])
        .sort_values(["participant", "session"])
        .reset_index(drop=True)
    )


def likert_items(responses: pd.DataFrame) -> pd.DataFrame:
    """Wide item table: one row per participant, session and metric; columns
    ``affirmative`` and ``negated_reversed`` (6 − rating); one rating each, as
    `load_export` refuses conflicting repeats and counts identical ones once."""
    if responses.empty:
        return pd.DataFrame(
            columns=["participant", "session", "metric", "affirmative", "negated_reversed"]
        )
    r = responses.assign(
        coded=np.where(
            responses["polarity"] == "negated", 6 - responses["rating"], responses["rating"]
        ).astype("float64")
    )
    wide = r.pivot_table(
        index=["participant", "session", "metric"],
        columns="polarity",
        values="coded",
        aggfunc="mean",
    )
    wide = wide.reindex(columns=["affirmative", "negated"]).rename(
        columns={"negated": "negated_reversed"}
    )
    wide.columns.name = None
    return wide.reset_index()


def likert_scores(
    responses: pd.DataFrame, groups: pd.Series, notes: list[str] | None = None
) -> pd.DataFrame:
    """Score per participant, session and metric: (affirmative + (6 − negated)) / 2.

    A metric answered with only one of its two statements gets no score (noted).
    """
    notes = notes if notes is not None else []
    items = likert_items(responses)
    if items.empty:
        return pd.DataFrame(columns=["participant", "session", "metric", "group", "score"])
    items["score"] = (items["affirmative"] + items["negated_reversed"]) / 2.0
    partial = int(items["score"].isna().sum())
    if partial:
        notes.append(f"{partial} Likert metric answer(s) lack one of the two statements: no score.")
    items["group"] = items["participant"].map(groups)
    return items.dropna(subset=["score"])[
        ["participant", "session", "metric", "group", "score"]
    ].reset_index(drop=True)

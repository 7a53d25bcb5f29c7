"""Synthetic study exports with known planted effects (or none), for regression tests,
pilots and benchmarks.

`SyntheticConfig` says what to plant; `synthetic_study` builds the frames in memory and
`write_export` writes them in the export format. Everything is generated per session
with numpy (no loop per step), from one seed. The study's conditions are data too
(``SyntheticConfig.conditions``, protocol-shaped entries written to study.json); the
defaults are the paper's three conditions and effects.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.signal import lfilter

from hcsf_analysis.conditions import Conditions, parse_conditions
from hcsf_analysis.labels import CORE_METRICS, FILTER_METRICS
from hcsf_analysis.load import StudyData, empty_frame
from hcsf_analysis.metric_table import default_section

__all__ = [
    "SyntheticConfig",
    "SyntheticStudy",
    "synthetic_responses",
    "synthetic_study",
    "write_export",
]

# The paper's conditions, as the shipped protocol states them (study.json's protocol.conditions).
PAPER_CONDITIONS: tuple[dict[str, Any], ...] = (
    {"code": "hcsf", "label": "HCSF", "filter": "hcsf", "gamma": 0.7, "candidates": 2000},
    {"code": "lrsf", "label": "LRSF", "filter": "lrsf", "threshold": 0.0},
    {"code": "unassisted", "label": "None", "filter": "none"},
)
PAPER_SIZES = {"hcsf": 29, "lrsf": 29, "unassisted": 25}

# Session-2 shift of the latent Likert score per metric and group (rating units),
# in the direction the paper reports.
PAPER_LIKERT = {
    "robustness": {"hcsf": 1.0, "lrsf": 0.5, "unassisted": 0.0},
    "agency": {"hcsf": 0.0, "lrsf": -1.0, "unassisted": 0.1},
    "comfort": {"hcsf": 0.0, "lrsf": -1.0, "unassisted": 0.1},
    "satisfaction": {"hcsf": 1.0, "lrsf": 0.0, "unassisted": 0.0},
    "trustworthiness": {"hcsf": 1.0, "lrsf": 0.5, "unassisted": 0.0},
    "predictability": {"hcsf": 0.0, "lrsf": -1.0, "unassisted": 0.0},
    "interpretability": {"hcsf": 0.0, "lrsf": 0.0, "unassisted": 0.0},
    "competence": {"hcsf": 1.0, "lrsf": 0.5, "unassisted": 0.0},
}

# Failures per minute in the assisted session (sessions without a filter use `base`).
PAPER_FAILURES = {"hcsf": 0.05, "lrsf": 0.15, "unassisted": 0.8}
# (intervention share of the session, interpolation λ towards the fallback action)
PAPER_FILTERS = {"hcsf": (0.25, 0.5), "lrsf": (0.20, 1.0)}


@dataclass(frozen=True)
class SyntheticConfig:
    """What a synthetic study looks like and which effects it plants.

    Attributes
    ----------
    conditions : tuple of dict
        The study's conditions as the protocol states them (``code``, ``label``, ``filter``
        and the filter's parameters), in protocol order; written to study.json. Sessions
        other than the assisted one are driven with the first condition of filter ``none``.
    sizes : dict
        Participants per group (condition code; default: the paper's 29, 29, 25).
    minutes : tuple of float
        Length of sessions 1, 2, 3 (paper: 5, 10, 5).
    hz : float
        Control rate of the steps (paper: 30 Hz).
    steps : bool
        Write steps.parquet (False: only the small files, for fast statistics tests).
    likert_shift : dict
        metric → group → session-2 shift of the latent score (0 everywhere: no effect).
    failures_per_min : dict
        group → failure rate in the assisted session; ``base_failures_per_min`` elsewhere.
    filters : dict
        group → (intervention share, λ): HCSF nudges (small λ, smooth ramps), LRSF
        switches to the fallback (λ = 1, abrupt). Groups not listed drive unassisted.
    assisted_session : int
        The session driven with the assigned filter.
    lap_m : float
        Length of the oval track (shorter: laps complete in short test sessions).
    analysis : dict or None
        study.json's ``protocol.analysis`` (margins and metric table); by default the
        documented defaults; None writes none (an export made before the section existed).
    seed : int
    """

    conditions: tuple[dict[str, Any], ...] = PAPER_CONDITIONS
    sizes: dict[str, int] = field(default_factory=lambda: dict(PAPER_SIZES))
    minutes: tuple[float, float, float] = (5.0, 10.0, 5.0)
    hz: float = 30.0
    steps: bool = True
    likert_shift: dict[str, dict[str, float]] = field(default_factory=lambda: dict(PAPER_LIKERT))
    failures_per_min: dict[str, float] = field(default_factory=lambda: dict(PAPER_FAILURES))
    base_failures_per_min: float = 0.8
    filters: dict[str, tuple[float, float]] = field(default_factory=lambda: dict(PAPER_FILTERS))
    assisted_session: int = 2
    lap_m: float = 1200.0
    analysis: dict[str, Any] | None = field(
        default_factory=lambda: default_section((*CORE_METRICS, *FILTER_METRICS))
    )
    seed: int = 0

    @classmethod
    def null(cls, **overrides: Any) -> SyntheticConfig:
        """A study with no group differences at all: same Likert scores, same failure
        rates, and one filter behaviour for both filter groups."""
        base = cls(**overrides)
        codes = base.study_conditions().codes
        same_filter = {
            c.code: (0.25, 0.5) for c in base.study_conditions().items if c.kind != "none"
        }
        return replace(
            base,
            likert_shift={m: dict.fromkeys(codes, 0.0) for m in PAPER_LIKERT},
            failures_per_min=dict.fromkeys(codes, base.base_failures_per_min),
            filters=overrides.get("filters", same_filter),
        )

    def study_conditions(self) -> Conditions:
        """``conditions`` as the analysis reads them from study.json."""
        return parse_conditions(list(self.conditions))

    def unassisted_code(self) -> str:
        """The condition of every session but the assisted one: the first of filter ``none``."""
        none = self.study_conditions().of_kind("none")
        if not none:
            raise ValueError("a synthetic study needs a condition with filter 'none'")
        return none[0].code


@dataclass
class SyntheticStudy:
    """The frames of one synthetic export (same names as the export files)."""

    study: dict[str, Any]
    participants: pd.DataFrame
    sessions: pd.DataFrame
    steps: pd.DataFrame | None
    events: pd.DataFrame
    responses: pd.DataFrame

    def to_study_data(self) -> StudyData:
        """The same study as `load_export` would return it, without writing files."""
        steps = self.steps if self.steps is not None else empty_frame("steps.parquet")
        steps = steps.assign(participant=steps["participant"].astype("category"))
        present = {"study.json", "participants.csv", "sessions.csv", "events.csv", "responses.csv"}
        if self.steps is not None:
            present.add("steps.parquet")
        conditions = parse_conditions(self.study["protocol"]["conditions"])
        return StudyData(
            study=self.study,
            participants=self.participants,
            sessions=self.sessions,
            steps=steps,
            events=self.events,
            responses=self.responses,
            ablation=empty_frame("ablation.csv"),
            conditions=conditions,
            present=present,
        )


def _participants(cfg: SyntheticConfig, rng: np.random.Generator) -> pd.DataFrame:
    codes = cfg.study_conditions().codes
    unknown = sorted(set(cfg.sizes) - set(codes))
    if unknown:
        raise ValueError(f"sizes name groups that are not conditions: {unknown}")
    groups = [g for g in codes for _ in range(cfg.sizes.get(g, 0))]
    n = len(groups)
    skill = rng.choice([1, 2, 3, 4, 5], size=n, p=[0.1, 0.6, 0.2, 0.07, 0.03])
    return pd.DataFrame(
        {
            "participant": [f"P{i + 1:03d}" for i in range(n)],
            "group": groups,
            "skill": skill,
            "assigned_at": "2026-01-01T09:00:00Z",
        }
    )


def _sessions(cfg: SyntheticConfig, participants: pd.DataFrame) -> pd.DataFrame:
    rows = []
    unassisted = cfg.unassisted_code()
    for p, g in participants[["participant", "group"]].itertuples(index=False):
        for s, minutes in enumerate(cfg.minutes, start=1):
            cond = g if s == cfg.assisted_session else unassisted
            n = round(minutes * 60 * cfg.hz)
            rows.append((p, s, cond, "completed", n / cfg.hz))
    # No clock times: an export built elsewhere may leave out started_at and ended_at.
    return pd.DataFrame(
        rows, columns=["participant", "session", "condition", "status", "duration_s"]
    )


def synthetic_questionnaire() -> dict[str, Any]:
    """The questionnaire the synthetic answers follow, shaped as study.json's
    ``protocol.questionnaire``: the paper's eight metrics, one affirmative (``METRIC_aff``)
    and one negated (``METRIC_neg``) statement each."""
    metrics = [
        {"id": m, "label": m.capitalize(), "group": "core" if m in CORE_METRICS else "filter"}
        for m in (*CORE_METRICS, *FILTER_METRICS)
    ]
    items = [
        {"id": f"{m['id']}_{polarity[:3]}", "metric": m["id"], "polarity": polarity,
         "text": f"(synthetic {polarity} {m['id']} statement)"}
        for m in metrics
        for polarity in ("affirmative", "negated")
    ]  # fmt: skip
    return {"metrics": metrics, "items": items}


def synthetic_responses(
    cfg: SyntheticConfig,
    participants: pd.DataFrame,
    rng: np.random.Generator,
    metrics: tuple[str, ...] = (*CORE_METRICS, *FILTER_METRICS),
) -> pd.DataFrame:
    """Likert answers: a latent score per participant and metric plus the planted session-2
    shift; each statement adds its own noise (predictability's items disagree most)."""
    frames = []
    n = len(participants)
    groups = participants["group"].to_numpy()
    for metric in metrics:
        trait = rng.normal(0.0, 0.7, size=n)
        noise = 1.6 if metric == "predictability" else 0.6
        sessions = (1, 2, 3) if metric in CORE_METRICS else (cfg.assisted_session,)
        for s in sessions:
            shift = np.array([cfg.likert_shift[metric].get(g, 0.0) for g in groups])
            latent = 3.0 + trait + rng.normal(0.0, 0.5, size=n)
            if s == cfg.assisted_session:
                latent = latent + shift
            aff = np.clip(np.rint(latent + rng.normal(0.0, noise, size=n)), 1, 5)
            neg = np.clip(np.rint(6.0 - latent + rng.normal(0.0, noise, size=n)), 1, 5)
            for polarity, rating in (("affirmative", aff), ("negated", neg)):
                frames.append(
                    pd.DataFrame(
                        {
                            "participant": participants["participant"].to_numpy(),
                            "session": s,
                            "item": f"{metric}_{polarity[:3]}",
                            "metric": metric,
                            "polarity": polarity,
                            "rating": rating.astype(int),
                            "answered_at": "2026-01-01T10:00:00Z",
                        }
                    )
                )
    return pd.concat(frames, ignore_index=True).sort_values(
        ["participant", "session"], kind="stable"
    )


def _smooth_noise(rng: np.random.Generator, n: int, tau_steps: float, size: int = 1) -> np.ndarray:
    """Unit-variance smooth noise: white noise through two first-order low-passes with
    time constant ``tau_steps`` (smooth enough that its third derivative stays small)."""
    a = np.exp(-1.0 / tau_steps)
    x = rng.normal(size=(size, n))
    for _ in range(3):
        x = lfilter([1 - a], [1, -a], x, axis=1)
    x /= max(float(x.std()), 1e-12)
    return x if size > 1 else x[0]


def _failure_times(rng: np.random.Generator, rate_per_min: float, seconds: float) -> np.ndarray:
    count = rng.poisson(rate_per_min * seconds / 60.0)
    return np.sort(rng.uniform(2.0, max(seconds - 2.0, 2.5), size=count))


def _session_steps(
    cfg: SyntheticConfig,
    rng: np.random.Generator,
    participant: str,
    session: int,
    condition: str,
    seconds: float,
    rate: float,
    speed: float,
) -> tuple[pd.DataFrame, list[tuple]]:
    """One session's ticks and events: smooth human input, the filter's change of it, a
    car on an oval of ``lap_m`` (resets jump back to the racing line) and an opponent nearby."""
    n = round(seconds * cfg.hz)
    t = np.arange(n) / cfg.hz
    human = np.tanh(_smooth_noise(rng, n, 0.6 * cfg.hz, size=3) * np.array([[0.5], [0.8], [0.6]]))
    human[1] = 0.5 + 0.5 * human[1]
    human[2] = np.clip(human[2] - 0.5, 0.0, 1.0)
    applied = human.copy()
    intervened = np.zeros(n, dtype=bool)
    share, lam = cfg.filters.get(condition, (0.0, 0.0))
    if share > 0:
        drive = _smooth_noise(rng, n, 1.0 * cfg.hz)
        intervened = drive > np.quantile(drive, 1.0 - share)
        fallback = np.tanh(_smooth_noise(rng, n, 2.0 * cfg.hz, size=3) * 1.5)
        fallback[1:] = np.abs(fallback[1:])
        weight = intervened.astype(float)
        if lam < 1.0:  # human-centred nudges: ramp in and out smoothly (~0.3 s)
            decay = np.exp(-3.0 / cfg.hz)
            for _ in range(2):
                weight = lfilter([1 - decay], [1, -decay], weight)
            weight = np.where(weight > 0.05, weight, 0.0)
            intervened = weight > 0.0
        applied = human + lam * weight * (fallback - human)
    applied = np.clip(applied, -1.0, 1.0)
    # position: oval of 1.2 km, lateral offset follows the applied steering with a lag
    fails = _failure_times(rng, rate, seconds)
    v = speed * (1.0 + 0.15 * _smooth_noise(rng, n, 5.0 * cfg.hz))
    arc = np.cumsum(v) / cfg.hz
    lateral = lfilter([1 - np.exp(-3.0 / cfg.hz)], [1, -np.exp(-3.0 / cfg.hz)], 2.0 * applied[0])
    reset_idx = np.searchsorted(t, fails + 0.1)
    for i in reset_idx:  # a reset puts the car back on the line: a jump, not a manoeuvre
        lateral[i:] -= lateral[i] if i < n else 0.0
    radius = cfg.lap_m / (2 * np.pi)
    theta = arc / radius
    x = (radius + lateral) * np.cos(theta)
    y = (radius + lateral) * np.sin(theta)
    z = 2.0 * np.sin(theta)
    opp = np.abs(8.0 * np.sin(2 * np.pi * t / 90.0 + rng.uniform(0, 6.3))) + rng.uniform(0.5, 1.5)
    lap = np.floor(arc / cfg.lap_m).astype(int)
    assisted = condition not in cfg.study_conditions().no_filter_codes()
    q_human = np.where(assisted, 0.3 - np.linalg.norm(applied - human, axis=0), np.nan)
    frame = pd.DataFrame(
        {
            "participant": participant,
            "session": session,
            "step": np.arange(n),
            "t": t,
            "human_steer": human[0],
            "human_throttle": human[1],
            "human_brake": human[2],
            "steer": applied[0],
            "throttle": applied[1],
            "brake": applied[2],
            "intervened": intervened,
            "q_human": q_human,
            "v": np.where(assisted, 0.3, np.nan),
            "margin": 1.0 + np.abs(lateral),
            "x": x,
            "y": y,
            "z": z,
            "speed": v,
            "opponent_distance": opp,
            "lap": lap,
        }
    )
    events = _events(participant, session, fails, t, opp, arc, cfg.lap_m, rng)
    return frame, events


def _events(participant, session, fails, t, opp, arc, lap_m, rng) -> list[tuple]:
    """Failures (collisions only when close to the opponent), resets and lap times."""
    out: list[tuple] = []
    near = np.interp(fails, t, opp) < 3.0 if len(t) else np.zeros(0, bool)
    for ft, close in zip(fails, near, strict=True):
        kind = "collision" if close and rng.random() < 0.7 else "out_of_track"
        out.append((participant, session, round(float(ft), 3), kind, np.nan))
        out.append((participant, session, round(float(ft) + 0.1, 3), "reset", np.nan))
    crossings = np.searchsorted(arc, lap_m * np.arange(1, int(arc[-1] // lap_m) + 1))
    lap_start = 0.0
    for idx in crossings:
        end = float(t[min(idx, len(t) - 1)])
        penalty = 8.0 * float(((fails > lap_start) & (fails <= end)).sum())
        out.append(
            (participant, session, round(end, 3), "lap", round(end - lap_start + penalty, 3))
        )
        lap_start = end
    return out


def _rates(cfg: SyntheticConfig, group: str, session: int, frailty: float) -> float:
    if session == cfg.assisted_session:
        return cfg.failures_per_min.get(group, cfg.base_failures_per_min) * frailty
    return cfg.base_failures_per_min * frailty


def synthetic_study(cfg: SyntheticConfig | None = None) -> SyntheticStudy:
    """Build a study's frames from ``cfg``.

    Examples
    --------
    >>> s = synthetic_study(SyntheticConfig(sizes={"hcsf": 2, "lrsf": 2, "unassisted": 2},
    ...                     minutes=(0.2, 0.4, 0.2)))
    >>> sorted(s.participants["group"].unique())
    ['hcsf', 'lrsf', 'unassisted']
    """
    cfg = cfg or SyntheticConfig()
    rng = np.random.default_rng(cfg.seed)
    participants = _participants(cfg, rng)
    sessions = _sessions(cfg, participants)
    responses = synthetic_responses(cfg, participants, rng)
    groups = participants.set_index("participant")["group"]
    frailty = dict(
        zip(participants["participant"], rng.lognormal(0.0, 0.3, len(participants)), strict=True)
    )
    pace = dict(
        zip(participants["participant"], rng.normal(7.0, 0.5, len(participants)), strict=True)
    )
    step_frames, events = [], []
    for p, s, cond, _, seconds in sessions.itertuples(index=False):
        rate = _rates(cfg, groups[p], s, frailty[p])
        speed = pace[p] * (1.0 + 0.03 * (s - 1))
        if cfg.steps:
            frame, ev = _session_steps(cfg, rng, p, s, cond, seconds, rate, speed)
            step_frames.append(frame)
        else:
            fails = _failure_times(rng, rate, seconds)
            t = np.arange(0.0, seconds, 1.0)
            opp = np.abs(8.0 * np.sin(2 * np.pi * t / 90.0)) + 1.0
            ev = _events(p, s, fails, t, opp, speed * t, cfg.lap_m, rng)
        events += ev
    ev_frame = pd.DataFrame(events, columns=["participant", "session", "t", "kind", "value"])
    return SyntheticStudy(
        study={
            "study": f"synthetic (seed {cfg.seed})",
            "exported_at": "2026-01-01T12:00:00Z",
            "protocol": {
                "synthetic": True,
                "minutes": list(cfg.minutes),
                "hz": cfg.hz,
                "conditions": [dict(c) for c in cfg.conditions],
                "questionnaire": synthetic_questionnaire(),
                **({} if cfg.analysis is None else {"analysis": cfg.analysis}),
            },
            "software": {"hcsf_analysis.synthetic": "1"},
        },
        participants=participants,
        sessions=sessions,
        steps=pd.concat(step_frames, ignore_index=True) if step_frames else None,
        events=ev_frame,
        responses=responses,
    )


def write_export(study: SyntheticStudy, folder: str | Path) -> Path:
    """Write ``study`` as an export folder (docs/data-format.md)."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    (out / "study.json").write_text(json.dumps(study.study, indent=2), encoding="utf-8")
    study.participants.to_csv(out / "participants.csv", index=False)
    study.sessions.to_csv(out / "sessions.csv", index=False)
    ev = study.events.copy()
    ev["value"] = ev["value"].map(lambda v: "" if pd.isna(v) else f"{v:g}")
    ev.to_csv(out / "events.csv", index=False)
    study.responses.to_csv(out / "responses.csv", index=False)
    if study.steps is not None:
        study.steps.to_parquet(out / "steps.parquet", index=False)
    return out

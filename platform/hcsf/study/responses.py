"""How a synthetic participant answers the questionnaire after a session (docs/simulate.md).

Two halves. `experience_of` reads one stored session run (its steps and events) and measures
what the driver went through: how often and how much the filter changed their input, how
abruptly, how often it caught the car, their failures, the ride's jerk, their laps. `answer`
turns an `Experience` and the person's `Traits` into 1–5 ratings of the items asked: a latent
score per metric (a base, the person's random effects and the effects of the experience,
parameters in ``hcsf/data/response_model.toml``), then each statement answered with its own
noise, a negated statement from the other end of the scale. The model never sees the
condition: group differences come only from what the filters did.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.protocol import Item
from hcsf.store.session_models import Event, SessionRun, Step

FAILURE_KINDS = ("out_of_track", "collision")
JERK_WINDOW, JERK_ORDER = 15, 3
"""Savitzky–Golay window (ticks) and order of the jerk, as the analysis computes it."""
TELEPORT_M = 5.0
"""A jump of the car longer than this between two ticks is a reset, not driving."""


class ResponseModelError(HcsfError):
    """A response-model file is malformed."""


@dataclass(frozen=True)
class Experience:
    """What one session was like for the driver, measured from its stored steps and events.

    ``share``: ticks on which the filter changed the input; ``im_mean``: mean I.M.
    ‖u_human − u‖₂ over all ticks, ``im_intervened`` over the intervened ones;
    ``abrupt_per_min``: Σ‖Δ(u − u_human)‖₂ per minute, how much the filter's change of the
    input itself jumped from tick to tick (switching to a fallback is one big jump, a nudge
    many small ones), and ``abruptness`` the same sum per intervention episode (0 without
    one); ``interventions_per_min``: intervention episodes (runs of intervened
    ticks); ``rescues_per_min``: episodes after which no failure followed within the
    rescue window; ``failures_per_min``: out-of-track and collision events; ``jerk_mean``
    (m/s³): mean ‖d³p/dt³‖ within stretches between resets; ``id_mean``: mean I.D.
    ‖u_t − u_{t−1}‖₂² of the applied input; ``laps`` completed and ``laps_per_min``.
    """

    minutes: float
    ticks: int
    share: float
    im_mean: float
    im_intervened: float
    abrupt_per_min: float
    abruptness: float
    interventions_per_min: float
    rescues_per_min: float
    failures_per_min: float
    jerk_mean: float
    id_mean: float
    laps: int
    laps_per_min: float

    @classmethod
    def calm(cls, minutes: float = 5.0, **values: float) -> Experience:
        """A session without interventions, failures or laps, with `values` changed (for tests)."""
        base = {f.name: 0 for f in fields(cls)} | {
            "minutes": minutes,
            "ticks": round(minutes * 1800),
        }
        return cls(**(base | values))


@dataclass(frozen=True)
class Effect:
    """``weight * (1 - exp(-max(x - offset, 0) / scale))`` added to `metric`, x = `feature`."""

    metric: str
    feature: str
    weight: float
    scale: float
    offset: float = 0.0

    def of(self, experience: Experience) -> float:
        x = max(float(getattr(experience, self.feature)) - self.offset, 0.0)
        return self.weight * -math.expm1(-x / self.scale)


@dataclass(frozen=True)
class ResponseModel:
    """The parameters of ``response_model.toml`` (docs/simulate.md), typed."""

    skill_weights: tuple[float, ...]
    rescue_window_s: float
    mood_sd: float
    offset_sd: float
    acquiescence_sd: float
    session_sd: float
    item_sd: float
    item_sd_by_metric: dict[str, float]
    base: dict[str, float]
    effects: tuple[Effect, ...]

    def item_noise(self, metric: str) -> float:
        return self.item_sd_by_metric.get(metric, self.item_sd)


@dataclass(frozen=True)
class Traits:
    """One person's random effects: general tendency, per-metric offsets, acquiescence."""

    mood: float
    acquiescence: float
    offsets: dict[str, float]


def packaged_model_path() -> Path:
    """The response model shipped in the package."""
    return Path(str(resources.files("hcsf") / "data" / "response_model.toml"))


def load_model(path: Path | None = None, metrics: Sequence[str] | None = None) -> ResponseModel:
    """Read a response model (default: the shipped one); a malformed file is one clear error.

    With `metrics` (the protocol's), every metric needs a base and every effect a known metric.
    """
    path = path or packaged_model_path()
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ResponseModelError(f"{path}: cannot read the response model: {e}") from None
    try:
        model = _parse(data)
    except (KeyError, TypeError, ValueError) as e:
        raise ResponseModelError(f"{path}: {e}") from None
    if metrics is not None:
        missing = [m for m in metrics if m not in model.base]
        unknown = sorted({e.metric for e in model.effects} - set(metrics))
        if missing or unknown:
            raise ResponseModelError(
                f"{path}: base lacks metrics {missing} / effects name unknown metrics {unknown}"
            )
    return model


def _parse(data: dict) -> ResponseModel:
    names = {f.name for f in fields(Experience)}
    effects = []
    for i, raw in enumerate(data.get("effects", [])):
        effect = Effect(str(raw["metric"]), str(raw["feature"]), float(raw["weight"]),
                        float(raw["scale"]), float(raw.get("offset", 0.0)))  # fmt: skip
        if effect.feature not in names:
            raise ValueError(
                f"effects[{i}].feature: {effect.feature!r} is not one of {sorted(names)}"
            )
        if not effect.scale > 0:
            raise ValueError(f"effects[{i}].scale must be > 0, got {effect.scale}")
        effects.append(effect)
    weights = tuple(float(w) for w in data["population"]["skill_weights"])
    if len(weights) != 5 or min(weights) < 0 or not math.isclose(sum(weights), 1.0, abs_tol=1e-6):
        raise ValueError("population.skill_weights: five probabilities (levels 1..5) summing to 1")
    traits, noise = data["traits"], data["noise"]
    return ResponseModel(
        skill_weights=weights,
        rescue_window_s=float(data["experience"]["rescue_window_s"]),
        mood_sd=float(traits["mood_sd"]),
        offset_sd=float(traits["offset_sd"]),
        acquiescence_sd=float(traits["acquiescence_sd"]),
        session_sd=float(noise["session_sd"]),
        item_sd=float(noise["item_sd"]),
        item_sd_by_metric={k: float(v) for k, v in noise.get("item_sd_by_metric", {}).items()},
        base={k: float(v) for k, v in data["base"].items()},
        effects=tuple(effects),
    )


# --- measuring a session --------------------------------------------------------------------


def experience_of(session: Session, run_id: int, model: ResponseModel) -> Experience:
    """The `Experience` of stored session run `run_id`, from its steps, events and duration."""
    run = session.get(SessionRun, run_id)
    if run is None:
        raise HcsfError(f"no session run {run_id}")
    cols = ("t", "human_steer", "human_throttle", "human_brake", "steer", "throttle", "brake",
            "intervened", "x", "y", "z")  # fmt: skip
    table = Step.__table__
    rows = session.execute(
        select(*(table.c[c] for c in cols))
        .where(table.c.session_run_id == run_id)
        .order_by(table.c.step)
    ).all()
    steps = np.array(rows, dtype=float).reshape(len(rows), len(cols))
    events = session.execute(
        select(Event.t, Event.kind).where(Event.session_run_id == run_id).order_by(Event.t)
    ).all()
    seconds = run.duration_s if run.duration_s is not None else (steps[-1, 0] if len(rows) else 0.0)
    return measure(steps, [(float(t), str(k)) for t, k in events], float(seconds), model)


def measure(
    steps: np.ndarray, events: Sequence[tuple[float, str]], seconds: float, model: ResponseModel
) -> Experience:
    """The `Experience` of one session: `steps` columns t, human_* (3), applied (3),
    intervened, x, y, z, one row per tick; `events` (t, kind)."""
    minutes = max(seconds, 1e-9) / 60.0
    n = len(steps)
    failures = [t for t, k in events if k in FAILURE_KINDS]
    laps = sum(1 for _, k in events if k == "lap")
    if n == 0:
        return Experience.calm(minutes, ticks=0, failures_per_min=len(failures) / minutes,
                               laps=laps, laps_per_min=laps / minutes)  # fmt: skip
    t, human, applied = steps[:, 0], steps[:, 1:4], steps[:, 4:7]
    intervened = steps[:, 7] > 0.5
    change = applied - human
    im = np.linalg.norm(change, axis=1)
    jumps = np.linalg.norm(np.diff(change, axis=0), axis=1)
    starts = np.flatnonzero(intervened & ~np.r_[False, intervened[:-1]])
    ends = np.flatnonzero(intervened & ~np.r_[intervened[1:], False])
    fail_t = np.asarray(failures, dtype=float)
    rescues = sum(
        1 for e in ends if not ((fail_t >= t[e]) & (fail_t <= t[e] + model.rescue_window_s)).any()
    )
    return Experience(
        minutes=minutes,
        ticks=n,
        share=float(intervened.mean()),
        im_mean=float(im.mean()),
        im_intervened=float(im[intervened].mean()) if intervened.any() else 0.0,
        abrupt_per_min=float(jumps.sum()) / minutes,
        abruptness=float(jumps.sum()) / len(starts) if len(starts) else 0.0,
        interventions_per_min=len(starts) / minutes,
        rescues_per_min=rescues / minutes,
        failures_per_min=len(failures) / minutes,
        jerk_mean=_jerk_mean(steps[:, 8:11], t, [e for e, k in events if k == "reset"]),
        id_mean=float((np.diff(applied, axis=0) ** 2).sum(axis=1).mean()) if n > 1 else 0.0,
        laps=laps,
        laps_per_min=laps / minutes,
    )


def _jerk_mean(pos: np.ndarray, t: np.ndarray, resets: Sequence[float]) -> float:
    """Mean ‖d³p/dt³‖ (Savitzky–Golay) over the windows that hold no reset or teleport."""
    from scipy.signal import savgol_coeffs

    n = len(pos)
    if n < JERK_WINDOW:
        return 0.0
    dt = float(np.median(np.diff(t)))
    brk = np.zeros(n, dtype=bool)
    brk[1:] = np.linalg.norm(np.diff(pos, axis=0), axis=1) > TELEPORT_M
    brk[np.clip(np.searchsorted(t, resets), 0, n - 1)] = True
    seg = np.cumsum(brk)
    half = JERK_WINDOW // 2
    coeffs = savgol_coeffs(JERK_WINDOW, JERK_ORDER, deriv=3, delta=dt, use="conv")
    d3 = np.stack([np.convolve(pos[:, k], coeffs, mode="same") for k in range(3)], axis=1)
    valid = np.zeros(n, dtype=bool)
    valid[half : n - half] = seg[: n - 2 * half] == seg[2 * half :]
    return float(np.linalg.norm(d3[valid], axis=1).mean()) if valid.any() else 0.0


# --- answering --------------------------------------------------------------------------------


def draw_traits(model: ResponseModel, metrics: Sequence[str], rng: np.random.Generator) -> Traits:
    """A person's random effects, drawn in `metrics` order."""
    mood = float(rng.normal(0.0, model.mood_sd))
    acquiescence = float(rng.normal(0.0, model.acquiescence_sd))
    offsets = {m: float(rng.normal(0.0, model.offset_sd)) for m in metrics}
    return Traits(mood, acquiescence, offsets)


def latent_score(
    model: ResponseModel, metric: str, experience: Experience, traits: Traits
) -> float:
    """A metric's score (1–5 scale, before session and item noise) after `experience`."""
    effect = sum(e.of(experience) for e in model.effects if e.metric == metric)
    return model.base[metric] + traits.mood + traits.offsets.get(metric, 0.0) + effect


def answer(
    model: ResponseModel,
    items: Sequence[Item],
    experience: Experience,
    traits: Traits,
    rng: np.random.Generator,
) -> dict[str, int]:
    """Ratings 1–5 of `items` (one questionnaire page) after a session like `experience`.

    Each metric's latent score gets one session draw; each statement agrees with it
    (affirmative) or with 6 minus it (negated, reverse-coded), plus acquiescence and the
    statement's own noise, rounded and clipped to the scale.
    """
    metrics = list(dict.fromkeys(i.metric for i in items))
    latent = {
        m: latent_score(model, m, experience, traits) + rng.normal(0.0, model.session_sd)
        for m in metrics
    }
    ratings = {}
    for item in items:
        score = latent[item.metric]
        agree = score if item.polarity == "affirmative" else 6.0 - score
        raw = agree + traits.acquiescence + rng.normal(0.0, model.item_noise(item.metric))
        ratings[item.id] = int(min(max(round(raw), 1), 5))
    return ratings

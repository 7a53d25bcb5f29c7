"""Hyperparameters of the safety-monitor training, as one dataclass loaded from TOML.

The defaults are the paper's values (section V and the appendix tables "Hyperparameters for
the Warmup & Initialization Phases" and "Hyperparameters for SAC Training") wherever one lab
PC's memory and time allow. Where they do not, the default departs and ``DEVIATIONS`` says why
(the figures of the machine that measured it are in docs/training.md); the model
card repeats that list. A TOML file may set any field; an unknown key or a value out of its
range is refused before anything runs, with the key named.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, fields
from fractions import Fraction
from pathlib import Path
from typing import Any

from hcsf.errors import HcsfError
from hcsf.safety.shaping import SHAPINGS, MarginShaping


class ConfigError(HcsfError):
    """A training configuration that cannot be used: unreadable, unknown key, bad value."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs, with the paper's values as defaults where possible.

    Times are in seconds of simulated time, distances in metres, steps are 30 Hz control steps.
    An "environment step" is one car advancing one control step; one batched step of
    ``n_cars`` cars is ``n_cars`` environment steps.
    """

    # --- run -------------------------------------------------------------------------------
    seed: int = 0
    deterministic: bool = True
    device: str = "auto"  # "auto" (CUDA when present), "cpu" or "cuda"
    torch_threads: int = 1
    total_env_steps: int = 6_000_000  # the shipped run's target; train_default.toml takes it
    max_wall_seconds: float = 0.0  # 0 = no wall-clock limit
    # --- environment --------------------------------------------------------------------------
    track: str = "default"  # "default" = the shipped hcsf-ring, else a track file path
    n_cars: int = 32
    n_opponents: int = 2
    train_phase_max_s: float = 20.0
    # --- networks and SAC (paper table "Hyperparameters for SAC Training") -------------------
    hidden: tuple[int, ...] = (256, 256, 256)
    learning_rate: float = 3e-4
    discount: float = 0.992
    discount_start: float = 0.9
    discount_anneal_env_steps: int = 1_000_000
    replay_size: int = 1_000_000
    batch_size: int = 256
    tau: float = 0.005
    alpha_init: float = 0.1
    alpha_min: float = 1e-4
    target_entropy: float = -3.0
    grad_steps_per_batch_step: int = 2
    learning_starts: int = 10_000
    # --- margin shaping: the transform of g the critic target reads (hcsf.safety.shaping) ---
    margin_shaping: str = "raw"  # "raw" (the paper), "capped" or "normalised"
    margin_cap_m: float = 0.5  # capped: safe margins above this count as this (m)
    margin_scale_m: float = 0.5  # normalised: margins divided by this distance (m)
    margin_failure_value: float = -0.5  # capped / normalised: the value of a failed state
    # --- warmup phase (paper table "Warmup & Initialization") ---------------------------------
    warmup_max_s: float = 25.0
    warmup_p_overtake: float = 0.6
    warmup_p_opponent: float = 0.25
    warmup_d_opponent_min: float = 6.0
    warmup_d_opponent_max: float = 36.0
    warmup_p_brake_episode: float = 0.4
    warmup_p_brake_step: float = 0.25
    warmup_brake_threshold: float = 0.6
    warmup_brake_speed: float = 40.0
    #: Not in the paper (0 = its experts only): the share of warmups driven by a synthetic
    #: novice (hcsf.sim.drivers.SyntheticDriver) of a skill drawn from warmup_novice_skills.
    warmup_p_novice: float = 0.0
    warmup_novice_skills: tuple[int, ...] = (1, 2)
    # --- initialization phase -------------------------------------------------------------------
    init_p_term: float = 0.2
    init_q_term: float = 2.0
    init_p_full_throttle: float = 0.4
    init_p_adversarial: float = 0.3
    init_p_random: float = 0.3
    init_p_mixed: float = 0.4
    init_adversarial_candidates: int = 32
    init_max_s: float = 10.0
    # --- logging and checkpoints ------------------------------------------------------------
    log_every_env_steps: int = 20_000
    checkpoint_every_seconds: float = 300.0
    checkpoint_every_env_steps: int = 0  # 0 = by time only
    checkpoints_kept: int = 2
    checkpoint_buffer_max: int = 1_000_000
    #: Not in the paper (1 = the last checkpoint's networks): monitor.safetensors is the
    #: weight average of the newest this many checkpoints (at most checkpoints_kept).
    monitor_average_checkpoints: int = 1
    progress_bar: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(
            self, "warmup_novice_skills", tuple(int(k) for k in self.warmup_novice_skills)
        )
        for key, check, rule in _RULES:
            value = getattr(self, key)
            if not check(value):
                raise ConfigError(f"config key {key!r}: {value!r} is out of range ({rule})")
        probs = self.init_p_adversarial + self.init_p_random + self.init_p_mixed
        if not math.isclose(probs, 1.0, abs_tol=1e-9):
            raise ConfigError(
                "config keys 'init_p_adversarial', 'init_p_random', 'init_p_mixed' must sum to 1 "
                f"(they sum to {probs:g})"
            )
        if self.warmup_d_opponent_min > self.warmup_d_opponent_max:
            raise ConfigError(
                "config key 'warmup_d_opponent_min' must not exceed 'warmup_d_opponent_max'"
            )
        if self.monitor_average_checkpoints > self.checkpoints_kept:
            raise ConfigError(
                f"config key 'monitor_average_checkpoints' ({self.monitor_average_checkpoints}) "
                f"must not exceed 'checkpoints_kept' ({self.checkpoints_kept}): only the kept "
                "checkpoints can be averaged"
            )
        if self.discount_start > self.discount:
            raise ConfigError("config key 'discount_start' must not exceed 'discount'")
        if self.margin_shaping == "capped" and self.init_q_term >= self.margin_cap_m:
            raise ConfigError(
                f"config key 'init_q_term' ({self.init_q_term:g}) must be below 'margin_cap_m' "
                f"({self.margin_cap_m:g}) with capped shaping: Q never exceeds the cap, so every "
                "initialization action would count as dangerous"
            )

    @property
    def shaping(self) -> MarginShaping:
        """The margin transform the critic target applies to g' (raw: the paper's)."""
        return MarginShaping(
            self.margin_shaping, self.margin_cap_m, self.margin_scale_m, self.margin_failure_value
        )

    def to_dict(self) -> dict[str, Any]:
        """A JSON- and TOML-friendly dict of every field."""
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        d["warmup_novice_skills"] = list(self.warmup_novice_skills)
        return d

    def discount_at(self, env_steps: int) -> float:
        """γ after ``env_steps``: linear from ``discount_start`` to ``discount`` (ISAACS-style)."""
        if self.discount_anneal_env_steps <= 0:
            return self.discount
        share = min(env_steps / self.discount_anneal_env_steps, 1.0)
        return self.discount_start + share * (self.discount - self.discount_start)


def _prob(v: object) -> bool:
    return isinstance(v, int | float) and 0.0 <= v <= 1.0


def _pos_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def _nonneg_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _pos(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and v > 0 and math.isfinite(v)


def _nonneg(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and v >= 0 and math.isfinite(v)


def _finite(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


_RULES: tuple[tuple[str, Any, str], ...] = (
    ("seed", _nonneg_int, "an integer >= 0"),
    ("deterministic", lambda v: isinstance(v, bool), "true or false"),
    ("device", lambda v: v in ("auto", "cpu", "cuda"), "'auto', 'cpu' or 'cuda'"),
    ("torch_threads", _pos_int, "an integer >= 1"),
    ("total_env_steps", _pos_int, "an integer >= 1"),
    ("max_wall_seconds", _nonneg, ">= 0 seconds; 0 = no limit"),
    ("track", lambda v: isinstance(v, str) and v != "", "'default' or a track file path"),
    ("n_cars", _pos_int, "an integer >= 1"),
    ("n_opponents", _nonneg_int, "an integer >= 0"),
    ("train_phase_max_s", _pos, "> 0 seconds"),
    ("hidden", lambda v: len(v) >= 1 and all(h >= 1 for h in v), "positive layer widths"),
    ("learning_rate", lambda v: _pos(v) and v < 1.0, "in (0, 1)"),
    ("discount", lambda v: _pos(v) and v < 1.0, "in (0, 1)"),
    ("discount_start", lambda v: _pos(v) and v < 1.0, "in (0, 1)"),
    ("discount_anneal_env_steps", _nonneg_int, "an integer >= 0"),
    ("replay_size", _pos_int, "an integer >= 1"),
    ("batch_size", _pos_int, "an integer >= 1"),
    ("tau", lambda v: _pos(v) and v <= 1.0, "in (0, 1]"),
    ("alpha_init", _pos, "> 0"),
    ("alpha_min", _nonneg, ">= 0"),
    ("target_entropy", lambda v: isinstance(v, int | float) and math.isfinite(v), "finite"),
    ("grad_steps_per_batch_step", _nonneg_int, "an integer >= 0"),
    ("learning_starts", _nonneg_int, "an integer >= 0"),
    ("margin_shaping", lambda v: v in SHAPINGS, "'raw', 'capped' or 'normalised'"),
    ("margin_cap_m", _pos, "> 0 m"),
    ("margin_scale_m", _pos, "> 0 m"),
    ("margin_failure_value", lambda v: _finite(v) and v < 0, "< 0: a failure stays a failure"),
    ("warmup_max_s", _nonneg, ">= 0 seconds"),
    ("warmup_p_overtake", _prob, "a probability in [0, 1]"),
    ("warmup_p_opponent", _prob, "a probability in [0, 1]"),
    ("warmup_d_opponent_min", _nonneg, ">= 0 m"),
    ("warmup_d_opponent_max", _nonneg, ">= 0 m"),
    ("warmup_p_brake_episode", _prob, "a probability in [0, 1]"),
    ("warmup_p_brake_step", _prob, "a probability in [0, 1]"),
    ("warmup_brake_threshold", lambda v: _prob(abs(v)), "a brake position in [-1, 1]"),
    ("warmup_brake_speed", _nonneg, ">= 0 m/s"),
    ("warmup_p_novice", _prob, "a probability in [0, 1]"),
    (
        "warmup_novice_skills",
        lambda v: len(v) >= 1 and all(1 <= k <= 5 for k in v),
        "one or more skill levels 1-5",
    ),
    ("init_p_term", _prob, "a probability in [0, 1]"),
    ("init_q_term", lambda v: isinstance(v, int | float) and math.isfinite(v), "finite"),
    ("init_p_full_throttle", _prob, "a probability in [0, 1]"),
    ("init_p_adversarial", _prob, "a probability in [0, 1]"),
    ("init_p_random", _prob, "a probability in [0, 1]"),
    ("init_p_mixed", _prob, "a probability in [0, 1]"),
    ("init_adversarial_candidates", _pos_int, "an integer >= 1"),
    ("init_max_s", _pos, "> 0 seconds"),
    ("log_every_env_steps", _pos_int, "an integer >= 1"),
    ("checkpoint_every_seconds", _nonneg, ">= 0 seconds; 0 = by steps only"),
    ("checkpoint_every_env_steps", _nonneg_int, "an integer >= 0; 0 = by time only"),
    ("checkpoints_kept", _pos_int, "an integer >= 1"),
    ("monitor_average_checkpoints", _pos_int, "an integer >= 1"),
    ("checkpoint_buffer_max", _nonneg_int, "an integer >= 0"),
    ("progress_bar", lambda v: isinstance(v, bool), "true or false"),
)

_FIELDS = {f.name: f for f in fields(TrainConfig)}

#: Where the defaults depart from the paper, and why (repeated in docs/model-card.md). A text
#: may name config keys in braces (and ``{update_ratio}``): `departures` fills in a run's values.
DEVIATIONS: dict[str, str] = {
    "replay_size": (
        "paper 2e7; here 1e6 by default: 2e7 transitions of two 133-float observations are "
        "about 22 GB, more memory than a lab PC can spare beside the simulator"
    ),
    "grad_steps_per_batch_step": (
        "paper N_UTD = 1 gradient step per environment step; here {grad_steps_per_batch_step} "
        "per batched step of n_cars = {n_cars} cars ({update_ratio} per environment step): on "
        "a CPU one gradient step of the paper-sized networks costs hundreds of times a "
        "simulated car step (docs/training.md)"
    ),
    "n_cars": (
        "paper: one Assetto Corsa car in real time; here 32 simulated cars stepped as one batch"
    ),
    "total_env_steps": (
        "paper 12.8 million environment steps over three weeks; here capped by the wall-clock "
        "budget of the run (max_wall_seconds)"
    ),
    "batch_size": (
        "none: 256 as the paper's SAC table (its section V text says 128; the table is taken)"
    ),
    "discount_start": (
        "paper: gamma = 0.992 fixed; here annealed linearly from 0.9 to 0.992 over the first "
        "discount_anneal_env_steps, as ISAACS anneals gamma, so that short runs propagate "
        "values faster early on"
    ),
    "train_phase_max_s": (
        "not in the paper (its training phase runs until failure); here a training phase "
        "ends after 20 s without failure and the car starts a new episode, so every car "
        "keeps cycling through warmup and initialization"
    ),
    "init_adversarial_candidates": (
        "not in the paper: the adversarial action is the Q-minimiser over 32 sampled actions"
    ),
    "init_max_s": "not in the paper: an initialization phase ends after 10 s at the latest",
    "alpha_init": "not in the paper (alpha is learned); initial value 0.1, clamped at alpha_min",
}


def departures(config: dict[str, Any] | None = None) -> dict[str, str]:
    """`DEVIATIONS` with a run's values filled in (``config``: its config.json; default: the
    defaults of `TrainConfig`), so that a card names the update ratio the run had."""
    values = {**TrainConfig().to_dict(), **(config or {})}
    steps, cars = int(values["grad_steps_per_batch_step"]), int(values["n_cars"])
    ratio = Fraction(steps, cars) if steps else Fraction(0)
    values["update_ratio"] = str(ratio)
    return {key: why.format(**values) for key, why in DEVIATIONS.items()}


def load_config(path: str | Path | None = None, **overrides: Any) -> TrainConfig:
    """Read a TOML training config (all keys optional; defaults as ``TrainConfig``).

    Raises
    ------
    ConfigError
        The file cannot be read or parsed, a key is unknown, or a value is out of range.
    """
    data: dict[str, Any] = {}
    if path is not None:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read config ({exc.strerror})") from exc
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{path}: not valid TOML ({exc})") from exc
    data.update(overrides)
    where = f"{path}: " if path is not None else ""
    for key, value in data.items():
        if key not in _FIELDS:
            raise ConfigError(f"{where}unknown config key {key!r}")
        data[key] = _coerce(key, value, where)
    try:
        return TrainConfig(**data)
    except ConfigError as exc:
        raise ConfigError(f"{where}{exc}") from None


def _coerce(key: str, value: Any, where: str) -> Any:
    """Check a TOML value's type against the field's default; ints are accepted for floats."""
    default = _FIELDS[key].default
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(default, tuple):
        ok = isinstance(value, list | tuple) and all(
            isinstance(h, int) and not isinstance(h, bool) for h in value
        )
        value = tuple(value) if ok else value
    else:
        ok = isinstance(value, type(default))
    if not ok:
        raise ConfigError(
            f"{where}config key {key!r}: expected {type(default).__name__}, got {value!r}"
        )
    return value


def packaged_config(name: str) -> Path:
    """Path of a config shipped in the package (``default`` or ``smoke``)."""
    from importlib import resources

    ref = resources.files("hcsf").joinpath("data", "safety", f"train_{name}.toml")
    return Path(str(ref))

"""Evaluating a monitor from dangerous start states: fallback failure rate and V's calibration.

Start states are drawn the way training draws them: each car runs the warmup phase and then
the initialization phase (with the evaluated monitor's own Q), and the state in which the
initialization phase ends *because an action's Q fell below the threshold* is a start state
(dangerous by the paper's criterion, and not failed, since g > 0 there). Each start state is
kept as a snapshot of the race and replayed, in one batch, under the monitor's deterministic
fallback policy and under scripted baselines for ``horizon_s``. A state is *recoverable* when
at least one of them keeps the car out of failure (g ≥ 0) over the horizon; the figures are
over the recoverable states. V(x₀) = Q(x₀, u_fb(x₀)) predicts the fallback's outcome by its
sign: V > 0 means "safe".
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hcsf.errors import HcsfError
from hcsf.safety.loading import load_monitor
from hcsf.safety.monitor import SafetyMonitor
from hcsf.safety.shaping import monitor_shaping
from hcsf.safety.training.config import TrainConfig
from hcsf.safety.training.phases import INIT, TRAIN, Phases, warmup_policies
from hcsf.sim import observation as ob
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.drivers import ExpertDriver, OvertakingDriver
from hcsf.sim.track import Track


class EvaluationError(HcsfError):
    """Bad arguments, or start states the evaluation cannot use (too few recoverable)."""


@dataclass
class EvalResult:
    """Figures of one evaluation (all JSON-serialisable); see ``to_json``."""

    states: int
    horizon_s: float
    failure_rate: float
    sign_accuracy: float
    unsafe_recall: float | None  # share of the failing starts V called unsafe; None: no failure
    failure_kinds: dict[str, int]  # how the fallback failed, counts over the failing starts
    confusion: dict[str, dict[str, int]]
    margin: dict[str, dict[str, float]]
    value: dict[str, dict[str, float]]
    drawn: dict[str, Any] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _stats(x: np.ndarray) -> dict[str, float]:
    if x.size == 0:
        return {"n": 0}
    q = np.percentile(x, [5, 50, 95])
    return {
        "n": int(x.size),
        "mean": float(x.mean()),
        "min": float(x.min()),
        "p5": float(q[0]),
        "median": float(q[1]),
        "p95": float(q[2]),
        "max": float(x.max()),
    }


#: Policies that may show a start state recoverable (besides the fallback itself): the
#: scripted expert at full and at 60% of the line's speed, and the overtaking driver.
RECOVERY_POLICIES = ("fallback", "expert", "expert_slow", "overtaking")

Policy = Callable[[BatchedRaceCore, np.ndarray], np.ndarray]

#: How a rollout's first failure happened (index = code; 0: no failure). A collision is told
#: apart by the nearest opponent's bearing from the ego's heading at that step: within 45° of
#: straight ahead the ego ran into it, beyond 135° it was hit from behind, else side by side.
#: A step that both leaves the track and collides counts as out_of_track.
FAILURE_KINDS = ("none", "out_of_track", "collision_ahead", "collision_beside", "collision_behind")
_BEARING = ob.index("opponent_direction")


def failure_kind(info: dict[str, np.ndarray], obs: np.ndarray) -> np.ndarray:
    """Code in `FAILURE_KINDS` of each car's failure in this step (0 where it did not fail)."""
    bearing = np.abs(np.degrees(obs[:, _BEARING] * ob.OBS_SCALE[_BEARING]))
    collision = np.select([bearing <= 45.0, bearing >= 135.0], [2, 4], 3)
    kind = np.where(info["out_of_track"], 1, collision)
    return np.where(info["failure"], kind, 0).astype(np.int64)


class StartStates:
    """Dangerous start states drawn the way training draws them, as core snapshots.

    Each car runs the warmup and initialization phases with the evaluated monitor's Q; the
    state in which its initialization phase ends because an action's Q fell below
    ``init_q_term`` (and the car has not failed) is a start state. The car then starts a new
    episode. ``take`` continues the same search, so successive calls never repeat a state.
    """

    def __init__(
        self,
        monitor: SafetyMonitor,
        track: Track,
        cars: int,
        n_opponents: int,
        seed: int,
        cfg: TrainConfig,
    ) -> None:
        self.cfg = cfg
        self.core_cfg = CoreConfig(n_opponents=n_opponents, max_episode_steps=None)
        self.core = BatchedRaceCore(track, cars, self.core_cfg, seed=seed)
        # The paper's expert warmups only, whatever the run drew: every monitor is evaluated
        # from start states drawn the same way.
        paper_warmup = replace(cfg, warmup_p_novice=0.0)
        self.phases = Phases(
            paper_warmup, cars, np.random.default_rng(seed + 1), self.core_cfg.control_hz
        )
        self.warmup = warmup_policies(paper_warmup, self.core.line, cars, seed)
        self.critic = monitor.critic.cpu().eval()
        self.obs = self.core.reset(seed=seed)
        self.steps = 0

    @torch.no_grad()
    def _q(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        m, k, _ = actions.shape
        o = torch.as_tensor(obs, dtype=torch.float32)[:, None, :].expand(m, k, obs.shape[-1])
        a = torch.as_tensor(actions, dtype=torch.float32)
        return self.critic.min_q(o.reshape(m * k, -1), a.reshape(m * k, -1)).reshape(m, k).numpy()

    def take(self, count: int, max_steps: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """The next ``count`` start states (snapshots) and their margins g(x₀)."""
        core, phases, cfg = self.core, self.phases, self.cfg
        snaps: list[dict[str, np.ndarray]] = []
        margins: list[np.ndarray] = []
        found = 0
        budget = self.steps + max_steps
        while found < count:
            self.steps += 1
            if self.steps > budget:
                raise EvaluationError(
                    f"only {found} of {count} start states after {max_steps} simulated steps"
                )
            action = phases.warmup_actions(core, self.warmup)
            init_rows, init_act, init_q = phases.init_actions(self.obs, self._q)
            action[init_rows] = init_act
            before = phases.phase.copy()
            self.obs, _, terminated, _, info = core.step(action)
            phases.advance(info, init_rows, init_q)
            dangerous = np.zeros(core.n, bool)
            dangerous[init_rows[init_q < cfg.init_q_term]] = True
            start = (before == INIT) & (phases.phase == TRAIN) & dangerous & ~info["failure"]
            rows = np.flatnonzero(start)
            if rows.size:
                snaps.append(core.snapshot(rows))
                margins.append(info["margin"][rows])
                found += rows.size
            # Every car that is not searching any more starts a new episode.
            restart = np.flatnonzero(start | terminated | (phases.phase == TRAIN))
            if restart.size:
                core.reset_envs(restart)
                phases.start(restart)
                self.obs = core.observe()
        snap = {k: np.concatenate([s[k] for s in snaps])[:count] for k in snaps[0]}
        return snap, np.concatenate(margins)[:count]


def rollout(
    track: Track,
    snap: dict[str, np.ndarray],
    policy: Policy,
    horizon: int,
    n_opponents: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Drive every snapshot's car ``horizon`` steps with ``policy`` (all in one batch).

    Returns whether each car failed (g < 0) within the horizon, its smallest margin, its
    observation at the start, and how it first failed (a `FAILURE_KINDS` code, 0: it did not).
    """
    k = snap["s"].shape[0]
    core = BatchedRaceCore(track, k, CoreConfig(n_opponents=n_opponents, max_episode_steps=None))
    core.reset(seed=0)
    core.restore(np.arange(k), snap)
    obs0 = obs = core.observe()
    failed = np.zeros(k, bool)
    lowest = np.full(k, np.inf)
    kind = np.zeros(k, np.int64)
    for _ in range(horizon):
        obs, _, _, _, info = core.step(policy(core, obs))
        kind = np.where(failed, kind, failure_kind(info, obs))
        failed |= info["failure"]
        lowest = np.minimum(lowest, info["margin"])
    return failed, lowest, obs0, kind


def _policies(monitor: SafetyMonitor, track: Track) -> dict[str, Policy]:
    """The fallback policy (deterministic) and the scripted recovery baselines."""
    policy = monitor.policy.cpu().eval()
    line = BatchedRaceCore(track, 1).line

    @torch.no_grad()
    def fallback(core: BatchedRaceCore, obs: np.ndarray) -> np.ndarray:
        return policy.deterministic(torch.as_tensor(obs, dtype=torch.float32)).numpy()

    def driving(driver: ExpertDriver | OvertakingDriver) -> Policy:
        return lambda core, obs: driver.action(core.view(), core.controls[: core.n])

    return {
        "fallback": fallback,
        "expert": driving(ExpertDriver(line)),
        "expert_slow": driving(ExpertDriver(line, speed_scale=0.6)),
        "overtaking": driving(OvertakingDriver(line)),
    }


@torch.no_grad()
def _values(monitor: SafetyMonitor, obs: np.ndarray) -> np.ndarray:
    """V(x) = min-twin Q(x, u_fb(x)) with the deterministic fallback."""
    o = torch.as_tensor(obs, dtype=torch.float32)
    critic, policy = monitor.critic.cpu().eval(), monitor.policy.cpu().eval()
    return critic.min_q(o, policy.deterministic(o)).numpy().astype(np.float64)


def _confusion(safe: np.ndarray, fail: np.ndarray) -> dict[str, dict[str, int]]:
    return {
        "predicted_safe": {
            "survived": int((safe & ~fail).sum()),
            "failed": int((safe & fail).sum()),
        },
        "predicted_unsafe": {
            "survived": int((~safe & ~fail).sum()),
            "failed": int((~safe & fail).sum()),
        },
    }


def evaluate(
    monitor: SafetyMonitor,
    track: Track,
    states: int = 1000,
    horizon_s: float = 5.0,
    cars: int = 100,
    n_opponents: int = 2,
    seed: int = 12345,
    phase_config: TrainConfig | None = None,
    max_draws: int | None = None,
    draw_with: SafetyMonitor | Path | None = None,
) -> EvalResult:
    """Fallback failure rate and V's calibration from ``states`` dangerous-but-recoverable states.

    Start states come from `StartStates`. Each is replayed under the fallback policy and the
    scripted baselines of `RECOVERY_POLICIES` for ``horizon_s``; it is *recoverable* when at
    least one of them keeps the car out of failure. States are drawn until ``states``
    recoverable ones are found (at most ``max_draws`` in all, default 20 × ``states``). The
    figures (failure rate, sign accuracy, confusion) are over the recoverable states; the
    failure rate and sign accuracy over every drawn state are reported beside them.

    The initialization phase steers by a Q, so each monitor draws its own start states. With
    ``draw_with``, that monitor's Q draws them instead: monitors evaluated with the same
    ``draw_with`` and seed are compared on the same states. A monitor *file* there is loaded
    (checked like `load_monitor`) and named in ``settings["drawn_with"]`` by its path and
    sha256, before any state is drawn.
    """
    if states < 1 or cars < 1 or horizon_s <= 0:
        raise EvaluationError("states and cars must be >= 1 and the horizon > 0")
    max_draws = max_draws or 20 * states
    drawer, drawn_with = _drawer(monitor, track, draw_with)
    cfg = phase_config or _phase_config(drawer)
    search = StartStates(drawer, track, min(cars, states), n_opponents, seed, cfg)
    horizon = round(horizon_s * search.core_cfg.control_hz)
    policies = _policies(monitor, track)
    step_budget = round(200 * (cfg.warmup_max_s + cfg.init_max_s) * search.core_cfg.control_hz)
    parts: list[dict[str, np.ndarray]] = []
    drawn = kept = 0
    while kept < states:
        if drawn >= max_draws:
            raise EvaluationError(
                f"only {kept} of {states} recoverable start states among {drawn} drawn"
            )
        count = min(max(states - kept, 50), max_draws - drawn)
        snap, g0 = search.take(count, step_budget)
        outcome = {
            name: rollout(track, snap, p, horizon, n_opponents) for name, p in policies.items()
        }
        failed = np.column_stack([outcome[name][0] for name in RECOVERY_POLICIES])
        part = {
            "g0": g0,
            "v0": _values(monitor, outcome["fallback"][2]),
            "fail": outcome["fallback"][0],
            "lowest": outcome["fallback"][1],
            "kind": outcome["fallback"][3],
            "recoverable": ~failed.all(axis=1),
            "survived_by": ~failed,
        }
        parts.append(part)
        drawn += count
        kept += int(part["recoverable"].sum())
    every = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    keep = np.flatnonzero(every["recoverable"])[:states]
    used = int(keep[-1]) + 1  # states drawn up to the last one kept
    pick = {k: v[keep] for k, v in every.items()}
    upto = {k: v[:used] for k, v in every.items()}
    v, g, mins, fail = pick["v0"], pick["g0"], pick["lowest"], pick["fail"]
    safe = v > 0
    return EvalResult(
        states=int(states),
        horizon_s=float(horizon_s),
        failure_rate=float(fail.mean()),
        sign_accuracy=float((safe == ~fail).mean()),
        unsafe_recall=_recall(safe, fail),
        failure_kinds=_kinds(pick["kind"]),
        confusion=_confusion(safe, fail),
        margin={
            "start": _stats(g),
            "min_over_horizon": _stats(mins),
            "min_over_horizon_survived": _stats(mins[~fail]),
        },
        value={
            "all": _stats(v),
            "survived": _stats(v[~fail]),
            "failed": _stats(v[fail]),
        },
        drawn={
            "states": used,
            "recoverable_share": float(upto["recoverable"].mean()),
            "failure_rate": float(upto["fail"].mean()),
            "sign_accuracy": float(((upto["v0"] > 0) == ~upto["fail"]).mean()),
            "unsafe_recall": _recall(upto["v0"] > 0, upto["fail"]),
            "failure_kinds": _kinds(upto["kind"]),
            "survival_by_policy": {
                name: float(upto["survived_by"][:, j].mean())
                for j, name in enumerate(RECOVERY_POLICIES)
            },
        },
        settings={
            "cars": search.core.n,
            "n_opponents": n_opponents,
            "seed": seed,
            "track": track.name,
            "monitor": monitor.info.training.get("config", {}).get("hidden"),
            "recovery_policies": list(RECOVERY_POLICIES),
            "drawn_with": drawn_with,
            "margin_shaping": monitor_shaping(monitor.info.training).to_dict(),
            "v_unit": monitor_shaping(monitor.info.training).unit,
            "init_q_term": cfg.init_q_term,
            "simulated_search_steps": search.steps,
        },
    )


def _phase_config(drawer: SafetyMonitor) -> TrainConfig:
    """The default phases, with the dangerous-Q threshold the drawing monitor was trained with:
    Q_term is in V's units, which a shaped margin changes (2 m for the paper's raw margin)."""
    recorded = drawer.info.training.get("config", {}).get("init_q_term")
    return TrainConfig() if recorded is None else TrainConfig(init_q_term=float(recorded))


def _drawer(
    monitor: SafetyMonitor, track: Track, draw_with: SafetyMonitor | Path | None
) -> tuple[SafetyMonitor, str]:
    """The monitor whose Q draws the start states, and how ``settings["drawn_with"]`` names it."""
    if draw_with is None:
        return monitor, "evaluated monitor"
    if isinstance(draw_with, SafetyMonitor):
        return draw_with, "another monitor"
    path = Path(draw_with)
    drawer = load_monitor(path, track)
    return drawer, f"{path} (sha256 {hashlib.sha256(path.read_bytes()).hexdigest()})"


def _recall(safe: np.ndarray, fail: np.ndarray) -> float | None:
    """Share of the failing starts that V called unsafe (None when none failed)."""
    return float((~safe[fail]).mean()) if fail.any() else None


def _kinds(kind: np.ndarray) -> dict[str, int]:
    """Counts of the failing starts by `FAILURE_KINDS` (without "none")."""
    return {name: int((kind == code).sum()) for code, name in enumerate(FAILURE_KINDS) if code}


def format_kinds(kinds: dict[str, int]) -> str:
    """The failure counts as one line, e.g. "out_of_track 24, collision_ahead 35, ..."."""
    return ", ".join(f"{name} {n}" for name, n in kinds.items())


def format_share(x: float | None) -> str:
    """A share as a percentage, "n/a" when there is none."""
    return "n/a" if x is None else f"{x:.1%}"


def format_table(r: EvalResult) -> str:
    """The figures as a plain-text table."""
    c = r.confusion
    lines = [
        f"start states               {r.states}",
        f"horizon                    {r.horizon_s:g} s",
        f"fallback failure rate      {r.failure_rate:.1%}",
        f"V sign accuracy            {r.sign_accuracy:.1%}",
        f"failing starts V flags     {format_share(r.unsafe_recall)}",
        f"fallback failures          {format_kinds(r.failure_kinds)}",
    ]
    if r.settings.get("v_unit"):
        lines.insert(1, f"V's unit                   {r.settings['v_unit']}")
    drawn_with = r.settings.get("drawn_with", "evaluated monitor")
    if drawn_with != "evaluated monitor":
        lines.insert(1, f"start states drawn with    {drawn_with}")
    if r.drawn:
        d = r.drawn
        by = ", ".join(f"{k} {v:.1%}" for k, v in d["survival_by_policy"].items())
        lines += [
            f"dangerous states drawn     {d['states']} ({d['recoverable_share']:.1%} recoverable)",
            f"  over all drawn: fallback failure rate {d['failure_rate']:.1%}, "
            f"V sign accuracy {d['sign_accuracy']:.1%}, "
            f"failing starts V flags {format_share(d['unsafe_recall'])}",
            f"  fallback failures over all drawn: {format_kinds(d['failure_kinds'])}",
            f"  survived the horizon: {by}",
        ]
    lines += [
        "",
        "confusion (rows: sign of V at the start; columns: outcome within the horizon)",
        f"  {'':<18}{'survived':>10}{'failed':>10}",
        f"  {'V > 0 (safe)':<18}{c['predicted_safe']['survived']:>10}"
        f"{c['predicted_safe']['failed']:>10}",
        f"  {'V <= 0 (unsafe)':<18}{c['predicted_unsafe']['survived']:>10}"
        f"{c['predicted_unsafe']['failed']:>10}",
        "",
        f"  {'statistic':<30}{'mean':>9}{'p5':>9}{'median':>9}{'p95':>9}",
    ]
    rows = (
        ("margin g at start (m)", r.margin["start"]),
        ("min margin over horizon (m)", r.margin["min_over_horizon"]),
        ("V at start, all", r.value["all"]),
        ("V at start, survived", r.value["survived"]),
        ("V at start, failed", r.value["failed"]),
    )
    for label, s in rows:
        if s.get("n", 0) == 0:
            lines.append(f"  {label:<30}{'(none)':>9}")
            continue
        lines.append(
            f"  {label:<30}{s['mean']:>9.3f}{s['p5']:>9.3f}{s['median']:>9.3f}{s['p95']:>9.3f}"
        )
    return "\n".join(lines)


def write_outputs(r: EvalResult, out: Path) -> tuple[Path, Path]:
    """``monitor.json`` and ``monitor.html`` (the table and the figures) in ``out``."""
    import html

    out.mkdir(parents=True, exist_ok=True)
    js = out / "monitor.json"
    js.write_text(json.dumps(r.to_json(), indent=1), encoding="utf-8")
    page = out / "monitor.html"
    page.write_text(
        "<!doctype html><html><head><meta charset='utf-8'><title>Safety monitor evaluation"
        "</title></head><body><h1>Safety monitor evaluation</h1><pre>"
        + html.escape(format_table(r))
        + "</pre><h2>Settings</h2><pre>"
        + html.escape(json.dumps(r.settings, indent=1))
        + "</pre></body></html>\n",
        encoding="utf-8",
    )
    return js, page

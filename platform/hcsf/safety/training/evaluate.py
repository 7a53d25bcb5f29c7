"""Evaluating a monitor from dangerous start states: fallback failure rate and V's calibration.

Start states are drawn the way training draws them: each car runs the warmup phase and then
the initialization phase (with the evaluated monitor's own Q), and the state in which the
initialization phase ends *because an action's Q fell below the threshold* is a start state
(dangerous by the paper's criterion, and not failed, since g > 0 there). From each start
state the monitor's deterministic fallback policy drives for ``horizon_s``; the car either
fails (g < 0) within the horizon or not. V(x₀) = Q(x₀, u_fb(x₀)) predicts that outcome by its
sign: V > 0 means "safe". Cars then start a new episode, until ``states`` outcomes are known.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hcsf.errors import HcsfError
from hcsf.safety.monitor import MonitorFileError, MonitorMismatchError, SafetyMonitor
from hcsf.safety.training.config import TrainConfig
from hcsf.safety.training.phases import INIT, TRAIN, Phases
from hcsf.safety.training.setup import monitor_expectation
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.drivers import ExpertDriver, OvertakingDriver
from hcsf.sim.track import Track

SEARCHING, ROLLOUT = 0, 1


class EvaluationError(HcsfError):
    """A monitor that cannot be evaluated (unreadable, mismatched) or bad arguments."""


def load_monitor(path: Path, track: Track) -> SafetyMonitor:
    """Load a monitor file and check it was trained for this simulator's layout, car, track."""
    try:
        return SafetyMonitor.load(path, **monitor_expectation(track))
    except (MonitorFileError, MonitorMismatchError) as exc:
        raise EvaluationError(str(exc)) from None


@dataclass
class EvalResult:
    """Figures of one evaluation (all JSON-serialisable); see ``to_json``."""

    states: int
    horizon_s: float
    failure_rate: float
    sign_accuracy: float
    confusion: dict[str, dict[str, int]]
    margin: dict[str, dict[str, float]]
    value: dict[str, dict[str, float]]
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


def evaluate(
    monitor: SafetyMonitor,
    track: Track,
    states: int = 1000,
    horizon_s: float = 5.0,
    cars: int = 100,
    n_opponents: int = 2,
    seed: int = 12345,
    phase_config: TrainConfig | None = None,
) -> EvalResult:
    """Draw ``states`` dangerous start states and roll the fallback policy out from each.

    Parameters
    ----------
    monitor : SafetyMonitor
    track : Track
    states : int
        How many start states (outcomes) to collect.
    horizon_s : float
        How long the fallback policy must keep the car out of failure (simulated seconds).
    cars : int
        Cars simulated at once.
    n_opponents : int
        Opponents per car (training uses 2).
    seed : int
    phase_config : TrainConfig, optional
        Warmup/initialization parameters (default: the paper's, as in TrainConfig()).
    """
    if states < 1 or cars < 1 or horizon_s <= 0:
        raise EvaluationError("states and cars must be >= 1 and the horizon > 0")
    cfg = phase_config or TrainConfig()
    core_cfg = CoreConfig(n_opponents=n_opponents, max_episode_steps=None)
    n = min(cars, states)
    core = BatchedRaceCore(track, n, core_cfg, seed=seed)
    rng = np.random.default_rng(seed + 1)
    phases = Phases(cfg, n, rng, core_cfg.control_hz)
    nominal, overtaking = ExpertDriver(core.line), OvertakingDriver(core.line)
    horizon = round(horizon_s * core_cfg.control_hz)
    critic, policy = monitor.critic.cpu().eval(), monitor.policy.cpu().eval()

    @torch.no_grad()
    def q_fn(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        m, k, _ = actions.shape
        o = torch.as_tensor(obs, dtype=torch.float32)[:, None, :].expand(m, k, obs.shape[-1])
        a = torch.as_tensor(actions, dtype=torch.float32)
        return critic.min_q(o.reshape(m * k, -1), a.reshape(m * k, -1)).reshape(m, k).numpy()

    @torch.no_grad()
    def fallback(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        o = torch.as_tensor(obs, dtype=torch.float32)
        u = policy.deterministic(o)
        return u.numpy().astype(np.float64), critic.min_q(o, u).numpy()

    mode = np.full(n, SEARCHING)
    t_roll = np.zeros(n, np.int64)
    min_margin = np.full(n, np.inf)
    v0, g0 = np.zeros(n), np.zeros(n)
    rec_v, rec_g, rec_min, rec_failed = [], [], [], []
    obs = core.reset(seed=seed)
    margin = np.full(n, np.inf)
    max_steps = 200 * (cfg.warmup_max_s + cfg.init_max_s + horizon_s) * core_cfg.control_hz
    steps = 0
    while len(rec_failed) < states:
        steps += 1
        if steps > max_steps:
            raise EvaluationError(
                f"only {len(rec_failed)} of {states} start states after {steps} steps"
            )
        action = phases.warmup_actions(core, nominal, overtaking)
        init_rows, init_act, init_q = phases.init_actions(obs, q_fn)
        action[init_rows] = init_act
        rolling = mode == ROLLOUT
        if rolling.any():
            action[rolling] = fallback(obs[rolling])[0]
        phase_before = phases.phase.copy()
        obs, _, terminated, _, info = core.step(action)
        margin = info["margin"]
        failed = info["failure"]
        phases.advance(info, init_rows, init_q)
        # Searching cars whose initialization ended on a dangerous action start a rollout.
        dangerous = np.zeros(n, bool)
        dangerous[init_rows[init_q < cfg.init_q_term]] = True
        start = (mode == SEARCHING) & (phase_before == INIT) & (phases.phase == TRAIN)
        start &= dangerous & ~failed
        # Rollouts: count steps, track the margin, settle the outcome.
        t_roll[rolling] += 1
        min_margin[rolling] = np.minimum(min_margin[rolling], margin[rolling])
        settled = rolling & (failed | (t_roll >= horizon))
        for i in np.flatnonzero(settled):
            rec_v.append(v0[i])
            rec_g.append(g0[i])
            rec_min.append(min_margin[i])
            rec_failed.append(bool(failed[i]))
        if start.any():
            rows = np.flatnonzero(start)
            v0[rows] = fallback(obs[rows])[1]
            g0[rows] = margin[rows]
            mode[rows], t_roll[rows], min_margin[rows] = ROLLOUT, 0, margin[rows]
        # New episodes: failures while searching, settled rollouts, stopped cars, timed-out
        # initialization phases (not dangerous by Q), and training phases not used here.
        timed_out = (mode == SEARCHING) & (phases.phase == TRAIN) & ~start
        restart = np.flatnonzero(settled | ((mode == SEARCHING) & terminated) | timed_out)
        if restart.size:
            core.reset_envs(restart)
            phases.start(restart)
            mode[restart] = SEARCHING
            obs = core.observe()
    v = np.array(rec_v[:states])
    g = np.array(rec_g[:states])
    mins = np.array(rec_min[:states])
    fail = np.array(rec_failed[:states])
    safe = v > 0
    confusion = {
        "predicted_safe": {
            "survived": int((safe & ~fail).sum()),
            "failed": int((safe & fail).sum()),
        },
        "predicted_unsafe": {
            "survived": int((~safe & ~fail).sum()),
            "failed": int((~safe & fail).sum()),
        },
    }
    return EvalResult(
        states=int(states),
        horizon_s=float(horizon_s),
        failure_rate=float(fail.mean()),
        sign_accuracy=float((safe == ~fail).mean()),
        confusion=confusion,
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
        settings={
            "cars": n,
            "n_opponents": n_opponents,
            "seed": seed,
            "track": track.name,
            "monitor": monitor.info.training.get("config", {}).get("hidden"),
            "simulated_steps": steps,
        },
    )


def format_table(r: EvalResult) -> str:
    """The figures as a plain-text table."""
    c = r.confusion
    lines = [
        f"start states               {r.states}",
        f"horizon                    {r.horizon_s:g} s",
        f"fallback failure rate      {r.failure_rate:.1%}",
        f"V sign accuracy            {r.sign_accuracy:.1%}",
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

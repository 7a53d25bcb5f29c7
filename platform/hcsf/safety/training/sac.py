"""SAC on the discounted safety Bellman equation over the batched simulator (CleanRL style).

Read top to bottom: the learner (networks, optimisers, one gradient step), then the training
loop (``train``): collect one batched step of every car in its phase, store the transitions,
take gradient steps, log, checkpoint, and at the end save the monitor file.

Conventions (docs/safety.md, docs/training.md):

* the target reads T(g'), the margin shaped by ``cfg.shaping`` (``hcsf.safety.shaping``;
  ``raw`` by default, the paper's g'); the buffer, the episodes and every failure test keep
  the raw margin (a failure is g' < 0);
* paper sign: V > 0 is safe; the critic target is
  y = (1 − γ)·g' + γ·min(g', min_i Q'_i(x', u')), and y = g' when x' failed (``losses``);
* g' is the margin of the state the step reached; a failure ends the episode and the car is
  put back on the reference path at rest; a car that stops for 10 s is reset too, but its last
  transition bootstraps (it did not fail);
* γ is annealed from ``discount_start`` to ``discount`` (ISAACS anneals γ as well);
* transitions of every phase go to the replay buffer (the learning is off-policy, and the
  warmup and initialization transitions are the "dangerous" data the phases exist for).
"""

from __future__ import annotations

import json
import math
import os
import random
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from hcsf.errors import HcsfError
from hcsf.safety.loading import OBS_LAYOUT_ID, car_id, obs_layout_hash
from hcsf.safety.losses import actor_loss, alpha_loss, critic_loss, critic_target, soft_update
from hcsf.safety.monitor import MonitorInfo, SafetyMonitor
from hcsf.safety.networks import NetworkShape, SquashedGaussianPolicy, TwinQNetwork
from hcsf.safety.training.buffer import ReplayBuffer
from hcsf.safety.training.checkpoint import (
    CheckpointError,
    list_checkpoints,
    load_latest_good,
    read_checkpoint,
    save_checkpoint,
)
from hcsf.safety.training.config import TrainConfig, load_config
from hcsf.safety.training.logs import CsvLog, write_report
from hcsf.safety.training.phases import INIT, TRAIN, WARMUP, Phases, warmup_policies
from hcsf.safety.training.setup import open_track
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.observation import OBS_DIM
from hcsf.sim.track import Track

ACTION_DIM = 3


class DeviceError(HcsfError):
    """The configured torch device is not present on this machine."""


def pick_device(name: str) -> torch.device:
    """``auto`` = CUDA when present, else the CPU; ``cuda`` without a CUDA device: DeviceError."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise DeviceError("config device = 'cuda' but no CUDA device is present")
    return torch.device(name)


def seed_everything(seed: int, deterministic: bool, threads: int) -> None:
    """Seed python, numpy and torch; in deterministic mode also force deterministic kernels."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    if deterministic:
        torch.use_deterministic_algorithms(True)


# ---------------------------------------------------------------------------- the learner


class SafetySAC:
    """Twin critics with target copies, the squashed-Gaussian fallback policy and learned α."""

    def __init__(self, cfg: TrainConfig, device: torch.device) -> None:
        self.cfg = cfg
        self.device = device
        self.shaping = cfg.shaping
        shape = NetworkShape(OBS_DIM, ACTION_DIM, cfg.hidden)
        self.critic = TwinQNetwork(shape).to(device)
        self.target_critic = TwinQNetwork(shape).to(device)
        self.target_critic.load_state_dict(self.critic.state_dict())
        self.policy = SquashedGaussianPolicy(shape).to(device)
        self.log_alpha = torch.tensor(math.log(cfg.alpha_init), device=device, requires_grad=True)
        self.q_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.learning_rate)
        self.pi_opt = torch.optim.Adam(self.policy.parameters(), lr=cfg.learning_rate)
        self.a_opt = torch.optim.Adam([self.log_alpha], lr=cfg.learning_rate)
        self.log_alpha_min = math.log(cfg.alpha_min) if cfg.alpha_min > 0 else -math.inf

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    def update(self, batch: dict[str, np.ndarray], discount: float) -> dict[str, float]:
        """One gradient step of the critics, the policy and α; soft update of the targets."""
        t = {k: torch.as_tensor(v, device=self.device) for k, v in batch.items()}
        obs, act, next_obs = t["obs"], t["action"], t["next_obs"]
        # The target reads the shaped margin T(g'); the buffer keeps the raw one (config.py).
        g_next = torch.as_tensor(self.shaping.apply(batch["g_next"]), device=self.device)
        # Critic: the discounted safety Bellman residual of both twins.
        y = critic_target(self.target_critic, self.policy, next_obs, g_next, t["failed"], discount)
        q1, q2 = self.critic(obs, act)
        q_loss = critic_loss(q1, q2, y)
        self.q_opt.zero_grad()
        q_loss.backward()
        self.q_opt.step()
        # Actor: maximise the twin minimum minus α·log π.
        alpha = self.log_alpha.exp().detach()
        pi, log_pi = self.policy.sample(obs)
        q1_pi, q2_pi = self.critic(obs, pi)
        pi_loss = actor_loss(q1_pi, q2_pi, log_pi, alpha)
        self.pi_opt.zero_grad()
        # Only the policy's gradients: the critics' would be thrown away (skips ~1/6 of the work).
        pi_loss.backward(inputs=list(self.policy.parameters()))
        self.pi_opt.step()
        # Temperature: towards the target entropy, clamped below at alpha_min.
        a_loss = alpha_loss(self.log_alpha, log_pi, self.cfg.target_entropy)
        self.a_opt.zero_grad()
        a_loss.backward()
        self.a_opt.step()
        with torch.no_grad():
            self.log_alpha.clamp_(min=self.log_alpha_min)
        soft_update(self.target_critic, self.critic, self.cfg.tau)
        return {
            "critic_loss": float(q_loss.detach()),
            "actor_loss": float(pi_loss.detach()),
            "mean_q": float(torch.minimum(q1, q2).detach().mean()),
        }

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Stochastic policy actions for a batch of observations (training phase)."""
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        return self.policy.sample(o)[0].cpu().numpy().astype(np.float64)

    @torch.no_grad()
    def q_candidates(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """min-twin Q of k candidate actions per observation: (m, D), (m, k, 3) -> (m, k)."""
        m, k, _ = actions.shape
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        o = o[:, None, :].expand(m, k, o.shape[-1]).reshape(m * k, -1)
        a = torch.as_tensor(actions, dtype=torch.float32, device=self.device).reshape(m * k, -1)
        return self.critic.min_q(o, a).reshape(m, k).cpu().numpy()

    def state_dict(self) -> dict[str, Any]:
        return {
            "critic": self.critic.state_dict(),
            "target_critic": self.target_critic.state_dict(),
            "policy": self.policy.state_dict(),
            "log_alpha": self.log_alpha.detach().cpu().clone(),
            "optimizers": {
                "q": self.q_opt.state_dict(),
                "pi": self.pi_opt.state_dict(),
                "alpha": self.a_opt.state_dict(),
            },
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.critic.load_state_dict(state["critic"])
        self.target_critic.load_state_dict(state["target_critic"])
        self.policy.load_state_dict(state["policy"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"].to(self.device))
        self.q_opt.load_state_dict(state["optimizers"]["q"])
        self.pi_opt.load_state_dict(state["optimizers"]["pi"])
        self.a_opt.load_state_dict(state["optimizers"]["alpha"])


# ------------------------------------------------------------------------- the training loop


@dataclass
class TrainResult:
    """What a training run produced."""

    out_dir: Path
    monitor_path: Path
    log_path: Path
    report_path: Path
    env_steps: int
    grad_steps: int
    wall_s: float
    resumed_from: Path | None
    refused_checkpoints: list[tuple[Path, str]]


class _Window:
    """Sums over one logging window (losses, failures, timing)."""

    def __init__(self, env_steps: int, grad_steps: int) -> None:
        self.t0 = time.perf_counter()
        self.env0, self.grad0 = env_steps, grad_steps
        self.losses: dict[str, float] = {"critic_loss": 0.0, "actor_loss": 0.0, "mean_q": 0.0}
        self.n_updates = 0
        self.train_episodes = 0
        self.failures = 0

    def add_update(self, stats: dict[str, float]) -> None:
        for k in self.losses:
            self.losses[k] += stats[k]
        self.n_updates += 1

    def mean(self, key: str) -> float:
        return self.losses[key] / self.n_updates if self.n_updates else float("nan")


def _rng_state(gen: np.random.Generator) -> str:
    return json.dumps(gen.bit_generator.state)


def _set_rng_state(gen: np.random.Generator, state: str) -> None:
    gen.bit_generator.state = json.loads(state)


def train(
    cfg: TrainConfig,
    out_dir: Path,
    resume: bool = False,
    echo: Any = print,
) -> TrainResult:
    """Train a safety monitor with ``cfg``, writing everything under ``out_dir``.

    Parameters
    ----------
    cfg : TrainConfig
    out_dir : Path
        Gets ``config.json``, ``train_log.csv``, ``report.html``, ``checkpoints/`` and
        ``monitor.safetensors``.
    resume : bool
        Continue from the newest good checkpoint in ``out_dir/checkpoints`` (networks,
        optimisers, α, replay buffer, RNG states, counters). The cars start new episodes.
    echo : callable
        Where one-line notices go (refused checkpoints, the final summary).
    """
    threads, deterministic = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    try:
        return _run(cfg, Path(out_dir), resume, echo)
    finally:  # leave the process's torch settings as they were
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(deterministic)


def _run(cfg: TrainConfig, out_dir: Path, resume: bool, echo: Any) -> TrainResult:
    """The body of ``train`` (which restores torch's global settings around it), in its steps:
    build the learner, restore it from a checkpoint if asked, run the loop, save the monitor."""
    ckpt_dir = _prepare_folder(out_dir, resume)
    track, core_cfg, learner = _build(cfg)
    resumed_from, refused = _restore(learner, cfg, ckpt_dir, echo) if resume else (None, [])
    (out_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=1), encoding="utf-8")
    log = CsvLog(out_dir / "train_log.csv", learner.env_steps if resume else None)
    obs = learner.core.reset().astype(np.float32)  # the core's generator: seeded, or restored
    phases = Phases(cfg, cfg.n_cars, learner.rng, core_cfg.control_hz)
    # Seeded from the run's seed and step count, so that a resumed run draws fresh novices.
    policies = warmup_policies(cfg, learner.core.line, cfg.n_cars,
                               seed=[cfg.seed, learner.env_steps])  # fmt: skip
    clock = _Clock(learner.wall_before)
    _loop(learner, cfg, obs, phases, policies, log, clock, ckpt_dir, echo)
    _checkpoint(learner, cfg, ckpt_dir, clock.wall())
    return _finish(learner, cfg, track.name, out_dir, clock.wall(), resumed_from, refused, echo)


@dataclass
class _Learner:
    """What a checkpoint holds: the agent, its replay buffer, the simulator (its generator),
    the phases' and minibatches' generator, and the counters."""

    agent: SafetySAC
    buffer: ReplayBuffer
    core: BatchedRaceCore
    rng: np.random.Generator
    env_steps: int = 0
    grad_steps: int = 0
    wall_before: float = 0.0
    """Wall-clock seconds of the runs this one resumes."""
    counters: dict[str, int] = field(
        default_factory=lambda: {"train_episodes": 0, "failures": 0, "episodes": 0}
    )


class _Clock:
    """The run's wall-clock seconds: those it resumes plus those since this process started
    its loop."""

    def __init__(self, before: float) -> None:
        self.before = before
        self.start = time.perf_counter()

    def wall(self, now: float | None = None) -> float:
        return self.before + (time.perf_counter() if now is None else now) - self.start


def _prepare_folder(out_dir: Path, resume: bool) -> Path:
    """Make ``out_dir``; refuse one that holds a run unless resuming. Returns its checkpoints/."""
    out_dir.mkdir(parents=True, exist_ok=True)
    ckpt_dir = out_dir / "checkpoints"
    if not resume and list_checkpoints(ckpt_dir):
        raise CheckpointError(
            f"{out_dir} already holds a training run; pass --resume or choose another --out"
        )
    return ckpt_dir


def _build(cfg: TrainConfig) -> tuple[Track, CoreConfig, _Learner]:
    """Seed everything, then the track, the batched simulator, the agent and its buffer (in
    this order: each draws from the generators the ones before it seeded)."""
    seed_everything(cfg.seed, cfg.deterministic, cfg.torch_threads)
    device = pick_device(cfg.device)
    track = open_track(cfg.track)
    core_cfg = CoreConfig(n_opponents=cfg.n_opponents, max_episode_steps=None)
    core = BatchedRaceCore(track, cfg.n_cars, core_cfg, seed=cfg.seed)
    rng = np.random.default_rng(cfg.seed + 1)  # phases and minibatches
    agent = SafetySAC(cfg, device)
    buffer = ReplayBuffer(cfg.replay_size, OBS_DIM, ACTION_DIM)
    return track, core_cfg, _Learner(agent, buffer, core, rng)


def _restore(
    learner: _Learner, cfg: TrainConfig, ckpt_dir: Path, echo: Any
) -> tuple[Path, list[tuple[Path, str]]]:
    """Load the newest good checkpoint into ``learner``: networks, optimisers, α, buffer, the
    generators' states and the counters. Returns its path and the checkpoints refused."""
    loaded = load_latest_good(ckpt_dir)
    for path, reason in loaded.refused:
        echo(f"refused checkpoint {path.name}: {reason}")
    p = loaded.payload
    # Keys added since the checkpoint was written (margin shaping) take their defaults.
    if TrainConfig().to_dict() | p["config"] != cfg.to_dict():
        echo("note: resuming with a config that differs from the checkpoint's")
    learner.agent.load_state_dict(p)
    learner.buffer.load_ordered({k: v.numpy() for k, v in p["buffer"].items()})
    _set_rng_state(learner.rng, p["rng"]["phases"])
    _set_rng_state(learner.core.rng, p["rng"]["core"])
    torch.set_rng_state(p["rng"]["torch"])
    learner.env_steps, learner.grad_steps = int(p["env_steps"]), int(p["grad_steps"])
    learner.wall_before = float(p["counters"]["wall_s"])
    learner.counters = {k: int(p["counters"][k]) for k in learner.counters}
    echo(f"resumed from {loaded.path.name} at {learner.env_steps} environment steps")
    return loaded.path, loaded.refused


def _checkpoint(learner: _Learner, cfg: TrainConfig, ckpt_dir: Path, wall_s: float) -> None:
    """Save everything a resumed run needs, with the run's wall-clock seconds so far."""
    payload = learner.agent.state_dict() | {
        "env_steps": learner.env_steps,
        "grad_steps": learner.grad_steps,
        "config": cfg.to_dict(),
        "buffer": {
            k: torch.from_numpy(np.ascontiguousarray(v))
            for k, v in learner.buffer.ordered(cfg.checkpoint_buffer_max).items()
        },
        "rng": {
            "phases": _rng_state(learner.rng),
            "core": _rng_state(learner.core.rng),
            "torch": torch.get_rng_state(),
        },
        "counters": learner.counters | {"wall_s": wall_s},
    }
    save_checkpoint(ckpt_dir, payload, cfg.checkpoints_kept)


def _loop(
    learner: _Learner,
    cfg: TrainConfig,
    obs: np.ndarray,
    phases: Phases,
    policies: Any,
    log: CsvLog,
    clock: _Clock,
    ckpt_dir: Path,
    echo: Any,
) -> None:
    """Until ``cfg.total_env_steps`` (or the wall-clock budget): act, step, learn, log and
    checkpoint."""
    last_ckpt_t, last_ckpt_steps = clock.start, learner.env_steps
    window = _Window(learner.env_steps, learner.grad_steps)
    bar = tqdm(total=cfg.total_env_steps, initial=learner.env_steps, disable=not cfg.progress_bar,
               unit="step", unit_scale=True, smoothing=0.05, mininterval=2.0,
               desc="train")  # fmt: skip
    while learner.env_steps < cfg.total_env_steps:
        obs = _collect(learner, obs, phases, policies, window)
        _learn(learner, cfg, window)
        bar.update(cfg.n_cars)
        # 5. Log, checkpoint, stop on the wall-clock budget.
        now = time.perf_counter()
        wall = clock.wall(now)
        out_of_time = cfg.max_wall_seconds > 0 and wall >= cfg.max_wall_seconds
        if learner.env_steps - window.env0 >= cfg.log_every_env_steps or out_of_time:
            row = _log_row(learner, cfg, window, now, wall)
            log.write(row)
            bar.set_postfix(steps_s=f"{row['env_steps_per_s']:.0f}", fail=f"{row['failure_rate']:.2f}",
                            q_loss=f"{row['critic_loss']:.3g}", alpha=f"{row['alpha']:.3g}",
                            refresh=False)  # fmt: skip
            window = _Window(learner.env_steps, learner.grad_steps)
        by_time = (
            cfg.checkpoint_every_seconds > 0 and now - last_ckpt_t >= cfg.checkpoint_every_seconds
        )
        by_steps = (
            cfg.checkpoint_every_env_steps > 0
            and learner.env_steps - last_ckpt_steps >= cfg.checkpoint_every_env_steps
        )
        if by_time or by_steps:
            _checkpoint(learner, cfg, ckpt_dir, clock.wall())
            last_ckpt_t, last_ckpt_steps = time.perf_counter(), learner.env_steps
        if out_of_time:
            echo(f"stopping: wall-clock budget of {cfg.max_wall_seconds:g} s reached")
            break
    bar.close()


def _collect(
    learner: _Learner, obs: np.ndarray, phases: Phases, policies: Any, window: _Window
) -> np.ndarray:
    """One batched step of every car: act by its phase, step, store the transitions, restart
    the cars whose episode or phase ended. Returns the next observations."""
    agent, core = learner.agent, learner.core
    # 1. Every car acts according to its phase.
    action = phases.warmup_actions(core, policies)
    init_rows, init_act, init_q = phases.init_actions(obs, agent.q_candidates)
    action[init_rows] = init_act
    training = phases.phase == TRAIN
    if training.any():
        action[training] = agent.act(obs[training])
    phase_before = phases.phase.copy()
    # 2. Step the simulator; store (x, u, g', x', failed) for every car.
    next_obs, _, terminated, _, info = core.step(action)
    next_obs = next_obs.astype(np.float32)
    failed = info["failure"]
    learner.buffer.add(obs, action.astype(np.float32), info["margin"], next_obs, failed)
    learner.env_steps += len(action)
    # 3. Phase changes; failed or stopped cars and finished training phases restart.
    over = phases.advance(info, init_rows, init_q)
    done = np.union1d(np.flatnonzero(terminated), over)
    ended_train = done[phase_before[done] == TRAIN]
    learner.counters["train_episodes"] += ended_train.size
    learner.counters["failures"] += int(failed[ended_train].sum())
    learner.counters["episodes"] += done.size
    window.train_episodes += ended_train.size
    window.failures += int(failed[ended_train].sum())
    if done.size:
        core.reset_envs(done)
        phases.start(done)
        policies.reset(done)
        next_obs = core.observe().astype(np.float32)
    return next_obs


def _learn(learner: _Learner, cfg: TrainConfig, window: _Window) -> None:
    """4. The gradient steps of one batched step, once the buffer holds enough."""
    if learner.buffer.size >= max(cfg.learning_starts, cfg.batch_size):
        discount = cfg.discount_at(learner.env_steps)
        for _ in range(cfg.grad_steps_per_batch_step):
            batch = learner.buffer.sample(cfg.batch_size, learner.rng)
            window.add_update(learner.agent.update(batch, discount))
            learner.grad_steps += 1


def _log_row(
    learner: _Learner, cfg: TrainConfig, window: _Window, now: float, wall: float
) -> dict[str, float]:
    """One train_log.csv row: the window's rates, failure rate and mean losses."""
    dt = max(now - window.t0, 1e-9)
    fr = window.failures / window.train_episodes if window.train_episodes else float("nan")
    return {
        "env_steps": learner.env_steps,
        "grad_steps": learner.grad_steps,
        "wall_s": wall,
        "env_steps_per_s": (learner.env_steps - window.env0) / dt,
        "grad_steps_per_s": (learner.grad_steps - window.grad0) / dt,
        "failure_rate": fr,
        "train_episodes": window.train_episodes,
        "failures": window.failures,
        "critic_loss": window.mean("critic_loss"),
        "actor_loss": window.mean("actor_loss"),
        "alpha": learner.agent.alpha,
        "mean_q": window.mean("mean_q"),
        "discount": cfg.discount_at(learner.env_steps),
        "buffer_size": learner.buffer.size,
    }


def _finish(
    learner: _Learner,
    cfg: TrainConfig,
    track_name: str,
    out_dir: Path,
    wall: float,
    resumed_from: Path | None,
    refused: list[tuple[Path, str]],
    echo: Any,
) -> TrainResult:
    """The monitor file (the final networks, or the average of the newest checkpoints) and
    the report; the one-line summary."""
    env_steps, grad_steps = learner.env_steps, learner.grad_steps
    monitor_path = out_dir / "monitor.safetensors"
    if cfg.monitor_average_checkpoints > 1:
        newest = list_checkpoints(out_dir / "checkpoints")[: cfg.monitor_average_checkpoints]
        write_averaged_monitor(newest[::-1], monitor_path, echo=echo)
    else:
        save_monitor(learner.agent, cfg, track_name, env_steps, grad_steps, wall, monitor_path)
    report = write_report(out_dir / "train_log.csv", out_dir / "report.html")
    echo(
        f"trained {env_steps} environment steps, {grad_steps} gradient steps in {wall:.0f} s; "
        f"monitor: {monitor_path}"
    )
    return TrainResult(out_dir, monitor_path, out_dir / "train_log.csv", report, env_steps,
                       grad_steps, wall, resumed_from, refused)  # fmt: skip


def save_monitor(
    agent: SafetySAC,
    cfg: TrainConfig,
    track_id: str,
    env_steps: int,
    grad_steps: int,
    wall_s: float,
    path: Path,
    source: dict[str, Any] | None = None,
) -> Path:
    """Write the trained critic and policy as a monitor file with what it was trained for
    (``source``: the checkpoints it was exported from, when it was)."""
    import platform

    info = MonitorInfo(
        obs_layout_id=OBS_LAYOUT_ID,
        obs_layout_hash=obs_layout_hash(),
        car_id=car_id(),
        track_id=track_id,
        obs_dim=OBS_DIM,
        action_dim=ACTION_DIM,
        hidden=cfg.hidden,
        training={
            "config": cfg.to_dict(),
            "margin_shaping": cfg.shaping.to_dict(),
            "env_steps": env_steps,
            "grad_steps": grad_steps,
            "wall_s": round(wall_s, 1),
            "machine": f"{platform.machine()} {platform.processor() or ''}".strip()
            + f", {os.cpu_count()} CPUs, device {agent.device}",
            "torch": torch.__version__,
        }
        | (source or {}),
    )
    critic = TwinQNetwork(info.shape)
    policy = SquashedGaussianPolicy(info.shape)
    critic.load_state_dict({k: v.cpu() for k, v in agent.critic.state_dict().items()})
    policy.load_state_dict({k: v.cpu() for k, v in agent.policy.state_dict().items()})
    return SafetyMonitor(critic, policy, info).save(path)


#: Config keys that must agree for checkpoints to be averaged: one run (seed), one network
#: shape, one meaning of Q (shaping, γ, track). Others may change between sittings.
SAME_RUN_KEYS = (
    "seed",
    "hidden",
    "track",
    "discount",
    "margin_shaping",
    "margin_cap_m",
    "margin_scale_m",
    "margin_failure_value",
)


def export_monitor(checkpoints: Sequence[Path], out: Path) -> Path:
    """Write the monitor of one training checkpoint, or the weight average of several, to
    ``out`` (a new file).

    Each checkpoint is a manifest (``ckpt-*.json``) or payload (``.pt``), or a run folder or
    its ``checkpoints/`` folder (then the newest good checkpoint). One checkpoint exports its
    networks exactly: a run's last checkpoint exports the run's own monitor. Several, of one
    run (`SAME_RUN_KEYS` equal), export the element-wise mean of their critic and policy
    weights (stochastic weight averaging), with the newest one's config, steps and wall time.

    Raises
    ------
    CheckpointError
        A checkpoint is missing, corrupt or refused, the checkpoints are not of one run, or
        ``out`` already exists.
    """
    if out.exists():
        raise CheckpointError(f"{out} already exists; choose another --out")
    if not out.parent.is_dir():
        raise CheckpointError(f"{out.parent}: no such folder for the monitor file")
    return write_averaged_monitor(checkpoints, out)


def write_averaged_monitor(checkpoints: Sequence[Path], out: Path, echo: Any = None) -> Path:
    """``export_monitor`` without the check that ``out`` is new. With ``echo`` (training's
    own monitor, which must not be lost at the end of a run) checkpoints not of the newest
    one's run are left out with a notice instead of refused."""
    if not checkpoints:
        raise CheckpointError("no checkpoint to export")
    loaded = [_networks_at(path) for path in checkpoints]
    newest = max(loaded, key=lambda item: item[1]["env_steps"])
    kept = []
    for manifest, payload in loaded:
        differ = [
            k for k in SAME_RUN_KEYS if payload["config"].get(k) != newest[1]["config"].get(k)
        ]
        if differ and echo is None:
            raise CheckpointError(
                f"{manifest}: not of the same run as {newest[0]} ({', '.join(differ)} differ); "
                "average one run's checkpoints"
            )
        if differ:
            echo(f"note: {manifest.name} left out of the average ({', '.join(differ)} differ)")
        else:
            kept.append((manifest, payload))
    loaded = kept
    cfg = load_config(None, **(TrainConfig().to_dict() | newest[1]["config"]))
    agent = SafetySAC(cfg, torch.device("cpu"))
    for net in ("critic", "policy"):
        states = [payload[net] for _, payload in loaded]
        mean = {k: torch.stack([s[k].float() for s in states]).mean(0) for k in states[0]}
        getattr(agent, net).load_state_dict(mean)
    names = [manifest.name for manifest, _ in loaded]
    source = {"exported_from": names[0]} if len(names) == 1 else {"averaged_from": names}
    if echo is not None:
        echo(f"monitor: the weight average of {', '.join(names)}")
    return save_monitor(
        agent,
        cfg,
        open_track(cfg.track).name,
        int(newest[1]["env_steps"]),
        int(newest[1]["grad_steps"]),
        float(newest[1]["wall_s"]),
        out,
        source=source,
    )


def _networks_at(path: Path) -> tuple[Path, dict[str, Any]]:
    """The manifest of the checkpoint at ``path`` and what ``export_monitor`` keeps of it
    (the networks, config, steps and wall time; the replay buffer is dropped at once)."""
    manifest, payload = _checkpoint_at(path)
    keep = {k: payload[k] for k in ("critic", "policy", "config", "env_steps", "grad_steps")}
    return manifest, keep | {"wall_s": float(payload["counters"]["wall_s"])}


def _checkpoint_at(path: Path) -> tuple[Path, dict[str, Any]]:
    """The manifest and payload ``export_monitor`` reads for ``path`` (see there)."""
    if path.is_dir():
        folder = path / "checkpoints" if (path / "checkpoints").is_dir() else path
        if not list_checkpoints(folder):
            raise CheckpointError(f"{path}: no training checkpoint in this folder")
        loaded = load_latest_good(folder)
        return loaded.path, loaded.payload
    manifest = path.with_suffix(".json") if path.suffix == ".pt" else path
    if not manifest.is_file():
        raise CheckpointError(f"{path}: no such checkpoint (give a ckpt-*.json or a run folder)")
    return manifest, read_checkpoint(manifest)


__all__ = [
    "INIT",
    "TRAIN",
    "WARMUP",
    "SafetySAC",
    "TrainResult",
    "export_monitor",
    "save_monitor",
    "train",
    "write_averaged_monitor",
]

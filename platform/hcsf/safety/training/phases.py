"""The paper's episode phases for N cars at once: warmup, initialization, training.

Each episode of a car starts at rest on the reference path. In the **warmup** phase an expert
policy (the overtaking driver with probability ``warmup_p_overtake``, else the nominal expert)
drives for a time drawn from [0, T_max]; it ends early, with probability ``warmup_p_opponent``
per step, when the car is within a distance drawn per episode from [d_min, d_max] of an
opponent, and, in episodes gated by ``warmup_p_brake_episode``, with probability
``warmup_p_brake_step`` per step of heavy braking (brake above the threshold at more than the
speed threshold). With probability ``warmup_p_novice`` (not in the paper; 0 by default) a
synthetic novice of a skill drawn from ``warmup_novice_skills`` drives the warmup instead, so
that the states its errors lead to (late braking, steering corrections) are in the replay
buffer too. The **initialization** phase then steers the car towards danger: per episode
an adversarial, random or mixed scheme, and with probability ``init_p_full_throttle`` the
full-throttle mode (throttle +1, brake -1, steering free). When the chosen action's Q falls
below ``init_q_term`` the phase ends with probability ``init_p_term``. The **training** phase
follows: the learner's policy drives until a failure (or ``train_phase_max_s``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hcsf.safety.training.config import TrainConfig
from hcsf.sim.core import BatchedRaceCore
from hcsf.sim.drivers import ExpertDriver, OvertakingDriver, SyntheticDriver
from hcsf.sim.raceline import RacingLine

WARMUP, INIT, TRAIN = 0, 1, 2
ADVERSARIAL, RANDOM, MIXED = 0, 1, 2
PHASE_NAMES = ("warmup", "init", "train")

#: Q for each car's candidate actions: (obs (m, D), actions (m, k, 3)) -> (m, k).
QFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass
class WarmupPolicies:
    """The drivers of the warmup phase: the paper's two experts and any synthetic novices."""

    nominal: ExpertDriver
    overtaking: OvertakingDriver
    novices: dict[int, SyntheticDriver] = field(default_factory=dict)  # by skill

    def reset(self, rows: np.ndarray) -> None:
        """Forget the novices' memory of cars that start a new episode."""
        for driver in self.novices.values():
            driver.reset(rows)


def warmup_policies(
    cfg: TrainConfig, line: RacingLine, n: int, seed: int | Sequence[int]
) -> WarmupPolicies:
    """The warmup drivers of a run of ``n`` cars; novices only where ``warmup_p_novice`` > 0."""
    novices = {}
    if cfg.warmup_p_novice > 0:
        seeds = np.random.SeedSequence(seed).spawn(len(cfg.warmup_novice_skills))
        for skill, ss in zip(cfg.warmup_novice_skills, seeds, strict=True):
            novices[skill] = SyntheticDriver(line, skill, n_cars=n, seed=ss)
    return WarmupPolicies(ExpertDriver(line), OvertakingDriver(line), novices)


class Phases:
    """Per-car phase bookkeeping and the phase-specific action choice.

    Parameters
    ----------
    cfg : TrainConfig
    n : int
        Number of cars.
    rng : numpy Generator
        The only source of randomness for the phases (checkpointed by the trainer).
    control_hz : float
        Control rate, to turn the phase durations (seconds) into steps.
    """

    def __init__(self, cfg: TrainConfig, n: int, rng: np.random.Generator, control_hz: float):
        self.cfg = cfg
        self.n = n
        self.rng = rng
        self.hz = control_hz
        self.phase = np.zeros(n, np.int64)
        self.steps = np.zeros(n, np.int64)  # steps spent in the current phase
        self.warmup_len = np.zeros(n, np.int64)
        self.overtake = np.zeros(n, bool)
        self.d_opponent = np.zeros(n)
        self.brake_gate = np.zeros(n, bool)
        self.novice = np.zeros(n, np.int64)  # skill of the warmup's novice; 0 = an expert
        self.scheme = np.zeros(n, np.int64)
        self.full_throttle = np.zeros(n, bool)
        self.start(np.arange(n))

    def start(self, rows: np.ndarray) -> None:
        """Begin a new episode (warmup) for ``rows``, drawing its random parameters."""
        rows = np.asarray(rows, np.int64)
        k, cfg, rng = rows.size, self.cfg, self.rng
        if k == 0:
            return
        self.phase[rows] = WARMUP
        self.steps[rows] = 0
        self.warmup_len[rows] = np.floor(rng.uniform(0.0, cfg.warmup_max_s, k) * self.hz)
        self.overtake[rows] = rng.random(k) < cfg.warmup_p_overtake
        self.d_opponent[rows] = rng.uniform(cfg.warmup_d_opponent_min, cfg.warmup_d_opponent_max, k)
        self.brake_gate[rows] = rng.random(k) < cfg.warmup_p_brake_episode
        probs = [cfg.init_p_adversarial, cfg.init_p_random, cfg.init_p_mixed]
        self.scheme[rows] = rng.choice(3, size=k, p=np.asarray(probs) / sum(probs))
        self.full_throttle[rows] = rng.random(k) < cfg.init_p_full_throttle
        if cfg.warmup_p_novice > 0:  # no draws otherwise: the paper's runs keep their streams
            novice = rng.random(k) < cfg.warmup_p_novice
            skills = rng.choice(np.asarray(cfg.warmup_novice_skills, np.int64), size=k)
            self.novice[rows] = np.where(novice, skills, 0)

    # ------------------------------------------------------------------ actions
    def warmup_actions(self, core: BatchedRaceCore, policies: WarmupPolicies) -> np.ndarray:
        """Increments of the warmup policies for every car (n, 3); only warmup rows are used."""
        view = core.view()
        controls = core.controls[: self.n]
        a_nom = policies.nominal.action(view, controls)
        a_ovt = policies.overtaking.action(view, controls)
        out = np.where(self.overtake[:, None], a_ovt, a_nom)
        for skill, driver in policies.novices.items():
            # Every novice drives every car, so that its memory follows each car's state.
            out = np.where((self.novice == skill)[:, None], driver.action(view, controls), out)
        return out

    def sample_actions(self, rows: np.ndarray, k: int) -> np.ndarray:
        """k candidate actions per row (len(rows), k, 3): from U_FT or the whole box."""
        out = self.rng.uniform(-1.0, 1.0, (rows.size, k, 3))
        ft = self.full_throttle[rows]
        out[ft, :, 1] = 1.0
        out[ft, :, 2] = -1.0
        return out

    def init_actions(
        self, obs: np.ndarray, q_fn: QFunction
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Initialization actions and their Q for the cars in that phase.

        Returns
        -------
        rows : (m,) indices of the cars in the initialization phase
        actions : (m, 3) the chosen actions
        q : (m,) Q(x, u) of the chosen actions
        """
        rows = np.flatnonzero(self.phase == INIT)
        if rows.size == 0:
            return rows, np.zeros((0, 3)), np.zeros(0)
        scheme = self.scheme[rows]
        coin = self.rng.random(rows.size) < 0.5
        adversarial = (scheme == ADVERSARIAL) | ((scheme == MIXED) & coin)
        k = self.cfg.init_adversarial_candidates
        cands = self.sample_actions(rows, k)
        # Random rows use their first candidate; adversarial rows the Q-minimiser.
        q = np.empty((rows.size, k))
        q[:, :1] = q_fn(obs[rows], cands[:, :1])
        if adversarial.any():
            q[adversarial, 1:] = q_fn(obs[rows[adversarial]], cands[adversarial, 1:])
        pick = np.where(adversarial, np.argmin(np.where(adversarial[:, None], q, np.inf), 1), 0)
        chosen = cands[np.arange(rows.size), pick]
        return rows, chosen, q[np.arange(rows.size), pick]

    # -------------------------------------------------------------- transitions
    def advance(
        self,
        info: dict[str, np.ndarray],
        init_rows: np.ndarray,
        init_q: np.ndarray,
    ) -> np.ndarray:
        """Move cars to their next phase after a step; returns cars whose episode is over.

        ``info`` is the simulator's step info (margin parts, speed, controls); ``init_rows`` and
        ``init_q`` the initialization cars of this step and Q of the actions they took. A car
        whose training phase reached ``train_phase_max_s`` ends its episode (returned); failed
        cars are ended by the caller.
        """
        cfg, rng = self.cfg, self.rng
        self.steps += 1
        # Warmup: time up, or early termination near an opponent or under heavy braking.
        warm = self.phase == WARMUP
        near = info["opponent_distance"] < self.d_opponent
        braking = (info["controls"][:, 2] > cfg.warmup_brake_threshold) & (
            info["speed"] > cfg.warmup_brake_speed
        )
        u = rng.random((2, self.n))
        early = (near & (u[0] < cfg.warmup_p_opponent)) | (
            self.brake_gate & braking & (u[1] < cfg.warmup_p_brake_step)
        )
        to_init = warm & ((self.steps >= self.warmup_len) | early)
        # Initialization: a dangerous action (Q below threshold) ends it with probability p_term.
        to_train = np.zeros(self.n, bool)
        if init_rows.size:
            danger = (init_q < cfg.init_q_term) & (rng.random(init_rows.size) < cfg.init_p_term)
            to_train[init_rows[danger]] = True
        to_train |= (self.phase == INIT) & (self.steps >= round(cfg.init_max_s * self.hz))
        over = (self.phase == TRAIN) & (self.steps >= round(cfg.train_phase_max_s * self.hz))
        self.phase[to_init] = INIT
        self.phase[to_train] = TRAIN
        self.steps[to_init | to_train] = 0
        return np.flatnonzero(over)

    # ----------------------------------------------------------------- state
    def state_dict(self) -> dict[str, np.ndarray]:
        """Per-car arrays (for checkpoints; the RNG is saved by the trainer)."""
        names = ("phase", "steps", "warmup_len", "overtake", "d_opponent", "brake_gate", "novice")
        return {k: getattr(self, k).copy() for k in (*names, "scheme", "full_throttle")}

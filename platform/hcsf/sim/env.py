"""Gymnasium environments over the batched core: one car, or N cars at once.

``RaceEnv`` is a standard ``gymnasium.Env``; ``RaceVectorEnv`` is a
``gymnasium.vector.VectorEnv`` that resets finished environments in the same
step (the terminal observation is in ``info["final_obs"]``). Both put a car
that failed back on the closest point of the reference path, at rest, as the
paper's rig does.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.follower import CarView
from hcsf.sim.observation import OBS_DIM
from hcsf.sim.track import Track
from hcsf.sim.track_io import default_circuit

OBSERVATION_SPACE = spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
ACTION_SPACE = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)


def _scalar_info(info: dict[str, np.ndarray], i: int = 0) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in info.items():
        out[key] = value[i].copy() if value.ndim > 1 else value.item(i)
    if out.get("last_lap_time") is not None and np.isnan(out["last_lap_time"]):
        out["last_lap_time"] = None  # no lap completed yet
    return out


class RaceEnv(gym.Env):
    """One ego car (GT3) racing opponents on a track; actions are control increments.

    Parameters
    ----------
    track : the circuit (default: the shipped hcsf-ring).
    seed : seed of the first reset.
    config : race configuration (opponents, rates, termination).

    ``reset(options={"s": metres})`` starts at an arc length; ``options={"closest":
    True}`` resets at the closest reference point (the default after a failure).
    ``step`` returns info with margin, edge_distance, opponent_distance,
    out_of_track, collision, x, y, z, speed, lap, lap_time, last_lap_time, nsp,
    failure and stationary.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self, track: Track | None = None, seed: int | None = None, config: CoreConfig | None = None
    ) -> None:
        self.core = BatchedRaceCore(track or default_circuit(), 1, config, seed=seed)
        self.observation_space = OBSERVATION_SPACE
        self.action_space = ACTION_SPACE
        self._seed = seed
        self._started = False
        self._failed = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (see the class docstring for ``options``)."""
        super().reset(seed=seed)
        options = options or {}
        closest = options.get("closest", self._failed and "s" not in options)
        if closest and self._started and seed is None:
            self.core.reset_envs(np.array([0]))
            obs = self.core.observe()
        else:
            start = options.get("s")
            obs = self.core.reset(seed=seed if seed is not None else self._seed, start_s=start)
            self._seed = None
        self._started = True
        self._failed = False
        return obs[0].astype(np.float32), {"s": float(self.core.s[0])}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One 30 Hz control step; ``action`` in [-1, 1]^3 (clipped), NaN refused."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        obs, reward, terminated, truncated, info = self.core.step(np.asarray(action)[None, :])
        self._failed = bool(info["failure"][0])
        return (
            obs[0].astype(np.float32),
            float(reward[0]),
            bool(terminated[0]),
            bool(truncated[0]),
            _scalar_info(info),
        )

    def view(self) -> CarView:
        """What a driver sees of the ego car (for ``Driver.act``)."""
        return self.core.view()

    @property
    def controls(self) -> np.ndarray:
        """Current absolute [steer, throttle, brake] of the ego car."""
        return self.core.controls[0].copy()


class RaceVectorEnv(VectorEnv):
    """N independent races stepped as one batch (no Python loop over cars).

    Finished environments are reset in the same step (``AutoresetMode.SAME_STEP``):
    a failed car goes back to the closest reference point at rest;
    ``info["final_obs"]`` holds terminal observations where ``info["_final_obs"]``.
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int,
        track: Track | None = None,
        seed: int | None = None,
        config: CoreConfig | None = None,
    ) -> None:
        self.core = BatchedRaceCore(track or default_circuit(), num_envs, config, seed=seed)
        self.num_envs = num_envs
        self.single_observation_space = OBSERVATION_SPACE
        self.single_action_space = ACTION_SPACE
        self.observation_space = gym.vector.utils.batch_space(OBSERVATION_SPACE, num_envs)
        self.action_space = gym.vector.utils.batch_space(ACTION_SPACE, num_envs)
        self._seed = seed

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every environment to the start (``options={"s": array}`` to choose where)."""
        options = options or {}
        obs = self.core.reset(
            seed=seed if seed is not None else self._seed, start_s=options.get("s")
        )
        self._seed = None
        return obs.astype(np.float32), {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step all environments; finished ones are reset at their closest reference point."""
        obs, reward, terminated, truncated, info = self.core.step(actions)
        done = terminated | truncated
        if done.any():
            rows = np.flatnonzero(done)
            info["final_obs"] = obs.astype(np.float32)
            info["_final_obs"] = done
            self.core.reset_envs(rows)
            obs = self.core.observe()
        return obs.astype(np.float32), reward, terminated, truncated, info

"""The replay buffer: preallocated numpy arrays of transitions (x, u, g', x', failed).

g' is the margin of the state the step reached and ``failed`` says whether that state is a
failure (docs/safety.md, "Where g is taken"). The buffer is a ring: when full, the oldest
transitions are overwritten.
"""

from __future__ import annotations

import numpy as np

FIELDS = ("obs", "action", "g_next", "next_obs", "failed")


class ReplayBuffer:
    """A fixed-capacity ring of transitions, float32 (``failed`` as bool).

    Parameters
    ----------
    capacity : int
    obs_dim, action_dim : int
    """

    def __init__(self, capacity: int, obs_dim: int, action_dim: int) -> None:
        self.capacity = int(capacity)
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.action = np.zeros((capacity, action_dim), np.float32)
        self.g_next = np.zeros(capacity, np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.failed = np.zeros(capacity, bool)
        self.pos = 0  # next row to write
        self.size = 0

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        g_next: np.ndarray,
        next_obs: np.ndarray,
        failed: np.ndarray,
    ) -> None:
        """Append a batch of k transitions (k rows in every argument)."""
        k = len(obs)
        idx = (self.pos + np.arange(k)) % self.capacity
        self.obs[idx] = obs
        self.action[idx] = action
        self.g_next[idx] = g_next
        self.next_obs[idx] = next_obs
        self.failed[idx] = failed
        self.pos = int((self.pos + k) % self.capacity)
        self.size = int(min(self.size + k, self.capacity))

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """A uniform minibatch (with replacement) of the stored transitions."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, batch_size)
        return {name: getattr(self, name)[idx] for name in FIELDS}

    def ordered(self, limit: int | None = None) -> dict[str, np.ndarray]:
        """The newest ``limit`` (default: all) stored transitions, oldest first (for checkpoints)."""
        k = self.size if limit is None else min(limit, self.size)
        idx = (self.pos - k + np.arange(k)) % self.capacity
        return {name: getattr(self, name)[idx] for name in FIELDS}

    def load_ordered(self, data: dict[str, np.ndarray]) -> None:
        """Refill from ``ordered()`` output (oldest first); keeps the newest that fit."""
        k = len(data["obs"])
        start = max(0, k - self.capacity)
        self.pos, self.size = 0, 0
        if k - start:
            self.add(*(np.asarray(data[name][start:]) for name in FIELDS))

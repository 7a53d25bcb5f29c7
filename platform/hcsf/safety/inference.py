"""float32 numpy copies of the monitor's networks for fast decisions on one state.

The filter decides one state at a time at 30 Hz; for such tiny batches torch's per-operation
overhead (microseconds per call) dominates the arithmetic, while numpy's calls into BLAS cost
about one microsecond. These classes hold weights exported from the torch modules and evaluate
the same functions (checked equal to torch within float32 tolerance in the tests).

The critic's first layer is split into an observation part, computed once per state, and an
action part, applied per candidate action with elementwise operations only. Every candidate's
value therefore depends only on that candidate's row and on the shape of the block it is
evaluated in, which is what lets the fast HCSF reproduce the dense one bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hcsf.safety.networks import SquashedGaussianPolicy, TwinQNetwork

F32 = np.float32


def _linear_layers(seq: object) -> list[tuple[np.ndarray, np.ndarray]]:
    """(W^T, b) as contiguous float32 arrays for every Linear in a torch Sequential."""
    import torch

    out = []
    for module in seq:  # type: ignore[attr-defined]
        if isinstance(module, torch.nn.Linear):
            w = module.weight.detach().to("cpu", torch.float32).numpy()
            b = module.bias.detach().to("cpu", torch.float32).numpy()
            out.append((np.ascontiguousarray(w.T), np.ascontiguousarray(b)))
    return out


@dataclass(frozen=True)
class CriticArrays:
    """One critic's weights: first layer split into observation and action parts."""

    w_obs: np.ndarray  # (obs_dim, H1)
    w_act: tuple[np.ndarray, ...]  # action_dim rows, each (H1,)
    b1: np.ndarray  # (H1,)
    hidden: tuple[tuple[np.ndarray, np.ndarray], ...]  # (W^T, b) for the hidden-to-hidden layers
    w_out: np.ndarray  # (H_last,)
    b_out: F32


class ExportedCritic:
    """Numpy twin critic: ``base`` once per state, then ``rows`` for blocks of actions."""

    def __init__(self, critic: TwinQNetwork) -> None:
        obs_dim = critic.shape.obs_dim
        self.twins: tuple[CriticArrays, ...] = tuple(
            self._export(q.net, obs_dim) for q in (critic.q1, critic.q2)
        )

    @staticmethod
    def _export(seq: object, obs_dim: int) -> CriticArrays:
        layers = _linear_layers(seq)
        w1, b1 = layers[0]
        w_out, b_out = layers[-1]
        return CriticArrays(
            w_obs=np.ascontiguousarray(w1[:obs_dim]),
            w_act=tuple(np.ascontiguousarray(row) for row in w1[obs_dim:]),
            b1=b1,
            hidden=tuple(layers[1:-1]),
            w_out=np.ascontiguousarray(w_out[:, 0]),
            b_out=F32(b_out[0]),
        )

    def base(self, obs: np.ndarray) -> tuple[np.ndarray, ...]:
        """Each twin's first-layer pre-activation from the observation alone, (H1,) float32."""
        return tuple(obs @ t.w_obs + t.b1 for t in self.twins)

    def rows(self, twin: int, base: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """One twin's Q for each row of ``actions`` (M, A) float32, given ``base``; returns (M,).

        Row i's result depends only on row i and on M (BLAS may pick another kernel for
        another M), never on the other rows' values.
        """
        t = self.twins[twin]
        z = base + actions[:, 0:1] * t.w_act[0]
        for j in range(1, len(t.w_act)):
            z += actions[:, j : j + 1] * t.w_act[j]
        h = np.maximum(z, F32(0.0), out=z)
        for w, b in t.hidden:
            z = h @ w
            z += b
            h = np.maximum(z, F32(0.0), out=z)
        return h @ t.w_out + t.b_out

    def min_rows(self, base: tuple[np.ndarray, ...], actions: np.ndarray) -> np.ndarray:
        """min over twins of Q for each row of ``actions``, (M,)."""
        return np.minimum(self.rows(0, base[0], actions), self.rows(1, base[1], actions))


class ExportedPolicy:
    """Numpy deterministic fallback action tanh(mean(x))."""

    def __init__(self, policy: SquashedGaussianPolicy) -> None:
        self.trunk = tuple(_linear_layers(policy.trunk))
        (self.w_mean, self.b_mean) = _linear_layers([policy.mean])[0]

    def action(self, obs: np.ndarray) -> np.ndarray:
        """The fallback action for one observation (obs_dim,) float32; returns (A,) float32."""
        h = obs
        for w, b in self.trunk:
            h = np.maximum(h @ w + b, F32(0.0))
        return np.tanh(h @ self.w_mean + self.b_mean)

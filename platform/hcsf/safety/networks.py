"""Torch networks of the learned safety monitor: twin safety critics and the fallback policy.

Both follow the paper (appendix "Training Details"): multilayer perceptrons with three hidden
layers of 256 ReLU units. The critic reads the observation and the action; the fallback policy is
a squashed Gaussian (SAC) whose deterministic action is ``tanh(mean)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

LOG_STD_MIN = -20.0
LOG_STD_MAX = 2.0


@dataclass(frozen=True)
class NetworkShape:
    """Sizes that fix the networks' parameter shapes.

    Parameters
    ----------
    obs_dim : int
        Length of the observation vector (133 for the paper's layout).
    action_dim : int
        Number of action channels (3: steer, throttle, brake; each in [-1, 1]).
    hidden : tuple of int
        Widths of the hidden layers (the paper: three layers of 256).
    """

    obs_dim: int = 133
    action_dim: int = 3
    hidden: tuple[int, ...] = (256, 256, 256)

    def __post_init__(self) -> None:
        if self.obs_dim < 1 or self.action_dim < 1:
            raise ValueError(
                f"obs_dim and action_dim must be >= 1, got {self.obs_dim}, {self.action_dim}"
            )
        if not self.hidden or any(int(h) < 1 for h in self.hidden):
            raise ValueError(f"hidden must list at least one positive width, got {self.hidden!r}")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int) -> nn.Sequential:
    """A ReLU perceptron: Linear-ReLU for each hidden width, then a linear output layer."""
    layers: list[nn.Module] = []
    width = in_dim
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


class QNetwork(nn.Module):
    """One safety critic Q(x, u): the observation and the action in, one value out."""

    def __init__(self, shape: NetworkShape) -> None:
        super().__init__()
        self.shape = shape
        self.net = mlp(shape.obs_dim + shape.action_dim, shape.hidden, 1)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q for each row of ``obs`` (B, obs_dim) and ``action`` (B, action_dim); returns (B,)."""
        return self.net(torch.cat([obs, action], dim=-1)).squeeze(-1)


class TwinQNetwork(nn.Module):
    """Two independent critics (double Q-learning); the monitor's Q is their minimum."""

    def __init__(self, shape: NetworkShape) -> None:
        super().__init__()
        self.shape = shape
        self.q1 = QNetwork(shape)
        self.q2 = QNetwork(shape)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Both critics' values, each (B,)."""
        return self.q1(obs, action), self.q2(obs, action)

    def min_q(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The pessimistic value min(Q1, Q2), (B,)."""
        q1, q2 = self(obs, action)
        return torch.minimum(q1, q2)


class SquashedGaussianPolicy(nn.Module):
    """The best-effort fallback policy: a tanh-squashed Gaussian over [-1, 1]^action_dim.

    Training samples from it (reparameterised, with the log-density corrected for the tanh);
    deployment uses the deterministic action ``tanh(mean)``.
    """

    def __init__(self, shape: NetworkShape) -> None:
        super().__init__()
        self.shape = shape
        self.trunk = mlp(shape.obs_dim, shape.hidden[:-1], shape.hidden[-1])
        self.mean = nn.Linear(shape.hidden[-1], shape.action_dim)
        self.log_std = nn.Linear(shape.hidden[-1], shape.action_dim)

    def _features(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.trunk(obs))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and clamped log standard deviation of the pre-squash Gaussian, each (B, A)."""
        h = self._features(obs)
        log_std = self.log_std(h).clamp(LOG_STD_MIN, LOG_STD_MAX)
        return self.mean(h), log_std

    def deterministic(self, obs: torch.Tensor) -> torch.Tensor:
        """The deployed fallback action tanh(mean), (B, A), inside [-1, 1]."""
        h = self._features(obs)
        return torch.tanh(self.mean(h))

    def sample(
        self, obs: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised sample u = tanh(mean + std·ε) and its log-density log π(u|x), (B,)."""
        mean, log_std = self(obs)
        std = log_std.exp()
        eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
        pre = mean + std * eps
        action = torch.tanh(pre)
        return action, squashed_log_prob(pre, mean, log_std)


def squashed_log_prob(pre: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """Log-density of tanh(pre) where pre ~ N(mean, exp(log_std)^2), summed over channels.

    Uses the stable identity log(1 - tanh(z)^2) = 2·(log 2 - z - softplus(-2z)).
    """
    normal = -0.5 * ((pre - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    log_det = 2.0 * (math.log(2.0) - pre - nn.functional.softplus(-2.0 * pre))
    return (normal - log_det).sum(dim=-1)

"""SAC on the discounted safety Bellman equation: the loss functions, as pure functions.

Sign convention of the paper: a larger value is safer, g(x) < 0 is failure. The critic target
for a transition (x, u, g', x') is

    y = (1 − γ)·g' + γ·min(g', min_i Q'_i(x', u')),   u' ~ π(·|x'),
    y = g'                                              when x' failed,

with g' = g(x'), the margin of the state the step reached (see docs/safety.md, "Where g is
taken"). The critic target gets no entropy bonus. The actor maximises the twin minimum minus
α·log π, and α is tuned towards a target entropy.
"""

from __future__ import annotations

import torch
from torch import nn

from hcsf.safety.networks import SquashedGaussianPolicy, TwinQNetwork


def safety_target(
    g_next: torch.Tensor, q_next: torch.Tensor, failed: torch.Tensor, discount: float
) -> torch.Tensor:
    """The discounted safety Bellman target y for a batch, (B,).

    Parameters
    ----------
    g_next : Tensor (B,)
        Margin g(x') of the state each step reached.
    q_next : Tensor (B,)
        min over the twin target critics of Q'(x', u'), u' drawn from the policy at x'.
    failed : Tensor (B,) of bool
        Whether x' is a failure (the episode ended there); there y = g'.
    discount : float
        γ in (0, 1]; the paper uses 0.992.
    """
    if not 0.0 < discount <= 1.0:
        raise ValueError(f"discount must be in (0, 1], got {discount}")
    y = (1.0 - discount) * g_next + discount * torch.minimum(g_next, q_next)
    return torch.where(failed, g_next, y)


@torch.no_grad()
def critic_target(
    target_critic: TwinQNetwork,
    policy: SquashedGaussianPolicy,
    next_obs: torch.Tensor,
    g_next: torch.Tensor,
    failed: torch.Tensor,
    discount: float,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """y for a batch: samples u' ~ π(·|x'), takes the twin target minimum, applies the target."""
    next_action, _ = policy.sample(next_obs, generator)
    q_next = target_critic.min_q(next_obs, next_action)
    return safety_target(g_next, q_next, failed, discount)


def critic_loss(q1: torch.Tensor, q2: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Sum of both critics' mean squared Bellman residuals; the target carries no gradient."""
    y = target.detach()
    return nn.functional.mse_loss(q1, y) + nn.functional.mse_loss(q2, y)


def actor_loss(
    q1_pi: torch.Tensor, q2_pi: torch.Tensor, log_pi: torch.Tensor, alpha: torch.Tensor | float
) -> torch.Tensor:
    """E[α·log π(u|x) − min(Q1, Q2)(x, u)], u ~ π(·|x): minimising it maximises safety."""
    return (alpha * log_pi - torch.minimum(q1_pi, q2_pi)).mean()


def alpha_loss(
    log_alpha: torch.Tensor, log_pi: torch.Tensor, target_entropy: float
) -> torch.Tensor:
    """SAC's temperature loss −E[log α·(log π + H̄)]: α grows when entropy is below H̄."""
    return -(log_alpha * (log_pi.detach() + target_entropy)).mean()


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak averaging θ' ← τ·θ + (1 − τ)·θ' (the paper: τ = 0.005)."""
    if not 0.0 <= tau <= 1.0:
        raise ValueError(f"tau must be in [0, 1], got {tau}")
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        t.mul_(1.0 - tau).add_(s, alpha=tau)

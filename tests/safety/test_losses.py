"""The SAC loss functions on the discounted safety Bellman equation: their math."""

from __future__ import annotations

import copy

import pytest
import torch

from hcsf.safety.losses import (
    actor_loss,
    alpha_loss,
    critic_loss,
    critic_target,
    safety_target,
    soft_update,
)
from hcsf.safety.networks import NetworkShape, SquashedGaussianPolicy, TwinQNetwork


def test_target_by_hand() -> None:
    g = torch.tensor([1.0, 2.0, -0.5, 0.3])
    q = torch.tensor([3.0, 0.5, 4.0, -2.0])
    failed = torch.tensor([False, False, True, False])
    y = safety_target(g, q, failed, discount=0.9)
    # (1-γ)g + γ min(g, q): 0.1 + 0.9·1; 0.2 + 0.9·0.5; failure: g; 0.03 + 0.9·(-2)
    torch.testing.assert_close(y, torch.tensor([1.0, 0.65, -0.5, -1.77]))


def test_target_never_exceeds_the_margin() -> None:
    gen = torch.Generator().manual_seed(0)
    g, q = torch.randn(1000, generator=gen), torch.randn(1000, generator=gen) * 3
    failed = torch.rand(1000, generator=gen) < 0.2
    assert (safety_target(g, q, failed, 0.992) <= g + 1e-6 * g.abs() + 1e-7).all()


def test_fixed_point_on_a_chain_to_failure_is_the_discounted_minimum() -> None:
    """Deterministic chain x0 → x1 → x2 → x3 (failed); margins g(x1..x3) = 3, 0.5, -1."""
    g_next = torch.tensor([3.0, 0.5, -1.0])  # margin of the state each step reaches
    failed = torch.tensor([False, False, True])
    for discount in (0.5, 0.992, 1.0):
        q = torch.zeros(3)
        for _ in range(50):  # value iteration: Q(x_t) from Q(x_{t+1}) (the policy is fixed)
            q_next = torch.cat([q[1:], torch.zeros(1)])
            q = safety_target(g_next, q_next, failed, discount)
        expected_2 = -1.0
        expected_1 = (1 - discount) * 0.5 + discount * min(0.5, expected_2)
        expected_0 = (1 - discount) * 3.0 + discount * min(3.0, expected_1)
        torch.testing.assert_close(q, torch.tensor([expected_0, expected_1, expected_2]))
    # with γ = 1 this is the undiscounted safety value: the minimum margin along the future
    assert q.tolist() == [-1.0, -1.0, -1.0]


def test_self_loop_converges_to_its_margin() -> None:
    q = torch.tensor([10.0])
    for _ in range(2000):
        q = safety_target(torch.tensor([0.7]), q, torch.tensor([False]), 0.99)
    assert q.item() == pytest.approx(0.7, abs=1e-6)


def test_bad_discount_is_refused() -> None:
    with pytest.raises(ValueError, match="discount"):
        safety_target(torch.zeros(1), torch.zeros(1), torch.tensor([False]), 0.0)


def test_critic_target_uses_the_twin_minimum_at_a_policy_sample() -> None:
    torch.manual_seed(0)
    shape = NetworkShape(obs_dim=6, hidden=(16, 16, 16))
    critic, policy = TwinQNetwork(shape), SquashedGaussianPolicy(shape)
    x_next = torch.randn(8, 6)
    g = torch.full((8,), 100.0)  # large margins: the target is (1-γ)g + γ·Q'
    failed = torch.zeros(8, dtype=torch.bool)
    y = critic_target(critic, policy, x_next, g, failed, 0.9, torch.Generator().manual_seed(3))
    u_next, _ = policy.sample(x_next, torch.Generator().manual_seed(3))
    with torch.no_grad():
        q_min = critic.min_q(x_next, u_next)
    torch.testing.assert_close(y, 0.1 * g + 0.9 * q_min)
    assert not y.requires_grad


def test_critic_loss_is_the_sum_of_both_residuals_and_stops_at_the_target() -> None:
    q1 = torch.tensor([1.0, 2.0], requires_grad=True)
    q2 = torch.tensor([0.0, 4.0], requires_grad=True)
    y = torch.tensor([1.0, 1.0], requires_grad=True)
    loss = critic_loss(q1, q2, y)
    assert loss.item() == pytest.approx((0 + 1) / 2 + (1 + 9) / 2)
    loss.backward()
    assert y.grad is None
    torch.testing.assert_close(q1.grad, torch.tensor([0.0, 1.0]))


def test_actor_loss_rewards_the_pessimistic_value() -> None:
    q1 = torch.tensor([1.0, 5.0], requires_grad=True)
    q2 = torch.tensor([2.0, 3.0], requires_grad=True)
    log_pi = torch.tensor([-1.0, -2.0])
    loss = actor_loss(q1, q2, log_pi, alpha=0.5)
    assert loss.item() == pytest.approx(((0.5 * -1 - 1) + (0.5 * -2 - 3)) / 2)
    loss.backward()
    # only the smaller twin carries gradient, with sign −1/B (raising it lowers the loss)
    torch.testing.assert_close(q1.grad, torch.tensor([-0.5, 0.0]))
    torch.testing.assert_close(q2.grad, torch.tensor([0.0, -0.5]))


def test_alpha_grows_when_entropy_is_below_target() -> None:
    log_alpha = torch.zeros((), requires_grad=True)
    # entropy estimate −log π = 0.5, target entropy 3 → below target → α must grow
    alpha_loss(log_alpha, torch.full((10,), -0.5), target_entropy=3.0).backward()
    assert log_alpha.grad is not None and log_alpha.grad.item() < 0  # gradient descent raises it
    log_alpha.grad = None
    alpha_loss(log_alpha, torch.full((10,), -5.0), target_entropy=3.0).backward()
    assert log_alpha.grad.item() > 0


def test_soft_update_is_polyak_averaging() -> None:
    torch.manual_seed(1)
    source = TwinQNetwork(NetworkShape(obs_dim=4, hidden=(8, 8, 8)))
    target = copy.deepcopy(source)
    for p in target.parameters():
        torch.nn.init.zeros_(p)
    soft_update(target, source, tau=0.005)
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        torch.testing.assert_close(t, 0.005 * s)
    with pytest.raises(ValueError, match="tau"):
        soft_update(target, source, tau=1.5)

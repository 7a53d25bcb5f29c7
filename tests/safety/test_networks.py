"""The monitor's torch networks: shapes, the fallback's range and the squashed log-density."""

from __future__ import annotations

import pytest
import torch
from torch.distributions import Normal, TransformedDistribution
from torch.distributions.transforms import TanhTransform

from hcsf.safety.networks import (
    NetworkShape,
    QNetwork,
    SquashedGaussianPolicy,
    TwinQNetwork,
    squashed_log_prob,
)


def test_paper_shapes_are_the_defaults() -> None:
    shape = NetworkShape()
    assert (shape.obs_dim, shape.action_dim, shape.hidden) == (133, 3, (256, 256, 256))
    q = QNetwork(shape)
    linears = [m for m in q.net if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [
        (136, 256),
        (256, 256),
        (256, 256),
        (256, 1),
    ]
    policy = SquashedGaussianPolicy(shape)
    trunk = [m for m in policy.trunk if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in trunk] == [(133, 256), (256, 256), (256, 256)]
    assert (policy.mean.out_features, policy.log_std.out_features) == (3, 3)


def test_shape_refuses_nonsense() -> None:
    with pytest.raises(ValueError, match="obs_dim"):
        NetworkShape(obs_dim=0)
    with pytest.raises(ValueError, match="hidden"):
        NetworkShape(hidden=())


def test_twin_critics_are_independent_and_min_is_pessimistic() -> None:
    torch.manual_seed(0)
    twin = TwinQNetwork(NetworkShape(obs_dim=7, action_dim=3, hidden=(16, 16, 16)))
    obs, act = torch.randn(32, 7), torch.rand(32, 3) * 2 - 1
    q1, q2 = twin(obs, act)
    assert q1.shape == q2.shape == (32,)
    assert not torch.equal(q1, q2)
    assert torch.equal(twin.min_q(obs, act), torch.minimum(q1, q2))


def test_deterministic_action_is_tanh_of_mean_and_in_range() -> None:
    torch.manual_seed(1)
    policy = SquashedGaussianPolicy(NetworkShape(obs_dim=9, hidden=(32, 32, 32)))
    obs = torch.randn(64, 9) * 100.0
    action = policy.deterministic(obs)
    mean, _ = policy(obs)
    assert torch.equal(action, torch.tanh(mean))
    assert action.abs().max() <= 1.0


def test_log_prob_matches_torch_tanh_transformed_normal() -> None:
    torch.manual_seed(2)
    mean = torch.randn(500, 3, dtype=torch.float64)
    log_std = torch.randn(500, 3, dtype=torch.float64).clamp(-3, 1)
    pre = mean + log_std.exp() * torch.randn(500, 3, dtype=torch.float64)
    reference = TransformedDistribution(Normal(mean, log_std.exp()), [TanhTransform()])
    expected = reference.log_prob(torch.tanh(pre)).sum(-1)
    finite = torch.isfinite(expected)
    assert finite.sum() > 400
    got = squashed_log_prob(pre, mean, log_std)
    torch.testing.assert_close(got[finite], expected[finite], rtol=1e-6, atol=1e-6)


def test_sampling_is_reproducible_with_a_generator_and_differentiable() -> None:
    torch.manual_seed(3)
    policy = SquashedGaussianPolicy(NetworkShape(obs_dim=5, hidden=(8, 8, 8)))
    obs = torch.randn(10, 5)
    a1, lp1 = policy.sample(obs, torch.Generator().manual_seed(7))
    a2, lp2 = policy.sample(obs, torch.Generator().manual_seed(7))
    assert torch.equal(a1, a2) and torch.equal(lp1, lp2)
    assert a1.shape == (10, 3) and lp1.shape == (10,)
    (a1.sum() + lp1.sum()).backward()
    assert policy.mean.weight.grad is not None and policy.log_std.weight.grad is not None

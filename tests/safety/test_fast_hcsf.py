"""The fast HCSF is exact: the same candidate index as the dense oracle, state for state.

Both searches evaluate every candidate with the same call on the same block shape, so they see
the same float32 bits; these tests check that over 10,000 random states and human inputs on a
random-initialised monitor and on one built so that the feasibility boundary often falls in
the middle of the segment.
"""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.safety.filters import CandidateGrid, FilterParams, HCSFFilter, make_filter
from hcsf.safety.monitor import SafetyMonitor

from .monitors import interesting_monitor, make_info


def _compare(hcsf: HCSFFilter, n_states: int, seed: int) -> np.ndarray:
    """Check fast == dense on random inputs; return the chosen indices."""
    rng = np.random.default_rng(seed)
    indices = np.empty(n_states, dtype=np.int64)
    for s in range(n_states):
        x = rng.normal(0.0, rng.uniform(0.2, 3.0), hcsf.obs_dim).astype(np.float32)
        u_h = rng.uniform(-1.0, 1.0, hcsf.action_dim).astype(np.float32)
        probe = hcsf.probe(x, u_h)
        fast, dense = hcsf.fast_index(probe, u_h), hcsf.dense_index(probe, u_h)
        assert fast == dense, f"state {s} (seed {seed}): fast {fast} != dense {dense}"
        indices[s] = fast[0]
    return indices


@pytest.mark.slow
def test_fast_equals_dense_on_10000_states() -> None:
    n = 2000
    monitors = {
        "random": SafetyMonitor.initialised(make_info(hidden=(16, 16, 16)), seed=3),
        "interesting": interesting_monitor(hidden=(16, 16, 16), seed=1, gain=20.0, bias=0.0),
    }
    for name, monitor in monitors.items():
        params = FilterParams(n_candidates=n, block_size=256, max_block_size=1024)
        hcsf = make_filter("hcsf", monitor, params)
        assert isinstance(hcsf, HCSFFilter)
        idx = _compare(hcsf, 5000, seed=11)
        interior = (idx > 0) & (idx < n - 1)
        if name == "interesting":
            # the boundary falls mid-segment often, and anywhere along it
            assert interior.mean() > 0.15, interior.mean()
            assert np.ptp(idx[interior]) > n // 2
            assert (idx == 0).mean() > 0.2


@pytest.mark.slow  # paper-size networks, every block shape
def test_fast_equals_dense_at_paper_size_and_block_shapes() -> None:
    """Paper-sized networks, N = 2000, with several block schedules (including ragged ones)."""
    monitor = interesting_monitor(hidden=(256, 256, 256), seed=2, gain=4.0, bias=0.05)
    for first, largest in ((32, 256), (64, 64), (37, 37), (1, 8)):
        params = FilterParams(block_size=first, max_block_size=largest)
        hcsf = make_filter("hcsf", monitor, params)
        idx = _compare(hcsf, 25, seed=first)  # type: ignore[arg-type]
        assert ((idx > 0) & (idx < 1999)).any()


def test_decide_matches_between_fast_and_dense_filters() -> None:
    monitor = interesting_monitor(hidden=(32, 32, 32), seed=5, gain=8.0, bias=0.05)
    fast = make_filter("hcsf", monitor)
    dense = make_filter("hcsf", monitor, {"search": "dense"})
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = rng.normal(0, 1, 133).astype(np.float32)
        u = rng.uniform(-1, 1, 3).astype(np.float32)
        a, b = fast.decide(x, u), dense.decide(x, u)
        assert (a.candidate_index, a.constraint_met) == (b.candidate_index, b.constraint_met)
        assert np.array_equal(a.u, b.u)


def test_grid_covers_every_interior_index_once() -> None:
    for n, first, largest in [(2000, 32, 256), (2000, 64, 64), (10, 3, 4), (3, 5, 5), (2, 4, 8)]:
        grid = CandidateGrid.build(n, first, largest)
        seen = np.concatenate(grid.blocks) if grid.n_blocks else np.array([], dtype=int)
        assert seen.tolist() == list(range(1, n - 1))  # every interior index once, in order
        sizes = [b.size for b in grid.blocks]
        assert all(s <= largest for s in sizes) and (not sizes or sizes[0] <= first)
        assert grid.lambdas[0] == 0.0 and grid.lambdas[-1] == 1.0
        for k in range(grid.n_blocks):
            # blocks ascend in λ, so the first feasible block holds the smallest feasible λ
            assert np.all(np.diff(grid.blocks[k]) == 1)
            if k:
                assert grid.blocks[k].min() > grid.blocks[k - 1].max()


def test_block_evaluation_is_deterministic_and_equals_torch() -> None:
    """The block routine is a pure function of its arguments, and it computes the network."""
    import torch

    monitor = interesting_monitor(hidden=(256, 256, 256), seed=2, gain=4.0)
    critic = monitor.np_critic
    grid = CandidateGrid.build(2000, 32, 256)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = rng.normal(size=133).astype(np.float32)
        u_h = rng.uniform(-1, 1, 3).astype(np.float32)
        u_fb = monitor.fallback_action(x)
        c0, c1 = critic.segment(critic.base(x), u_h, u_fb)
        for k in (0, 7, grid.n_blocks - 1):
            lam1 = grid.lam1[k]
            for twin, net in ((0, monitor.critic.q1), (1, monitor.critic.q2)):
                q = critic.block(twin, c0, c1, lam1)
                # equal arguments in other memory give equal bits
                again = critic.block(twin, c0.copy(), c1.copy(), lam1.copy())
                assert np.array_equal(q, again)
                acts = (1 - lam1[:, :1]) * u_h + lam1[:, :1] * u_fb
                with torch.no_grad():
                    obs = torch.from_numpy(np.repeat(x[None], len(lam1), 0))
                    expected = net(obs, torch.from_numpy(acts))
                scale = float(np.abs(expected.numpy()).max()) + 1e-3
                np.testing.assert_allclose(q, expected.numpy(), atol=2e-5 * scale, rtol=1e-4)

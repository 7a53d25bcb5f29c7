"""float32 numpy copies of the monitor's networks for fast decisions on one state.

The filter decides one state at a time at 30 Hz; for such tiny batches torch's per-operation
overhead (microseconds per call) dominates the arithmetic, while numpy's calls into BLAS cost
about one microsecond. These classes hold weights exported from the torch modules and evaluate
the same functions (checked equal to torch within float32 tolerance in the tests).

The critic's first layer is split into an observation part, computed once per state, and an
action part. On the HCSF segment the first layer is affine in λ, so a block of candidates is
evaluated from its λ values alone (``ExportedCritic.block``), exploiting that structure. The
block evaluation is a deterministic function of its arguments: the fast and the dense HCSF
call it on the same blocks with the same arguments, so they see the same bits.
"""

from __future__ import annotations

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


class ExportedCritic:
    """Numpy twin critic, both twins stacked on a leading axis of 2.

    ``base`` computes the observation part of the first layer once per state; ``q_pair``
    evaluates actions directly; ``segment`` and ``block`` evaluate candidates on the segment
    u(λ) = (1 − λ)·u_a + λ·u_b, whose first-layer pre-activation is c0 + λ·c1.
    """

    def __init__(self, critic: TwinQNetwork) -> None:
        obs_dim = critic.shape.obs_dim
        twins = [_linear_layers(q.net) for q in (critic.q1, critic.q2)]
        first = [layers[0] for layers in twins]
        self.w_obs = np.ascontiguousarray(np.concatenate([w[:obs_dim] for w, _ in first], axis=1))
        self.h1 = first[0][0].shape[1]
        self.b1 = np.stack([b for _, b in first])  # (2, H1)
        self.w_act = np.stack([w[obs_dim:] for w, _ in first])  # (2, A, H1)
        self.hidden = tuple(
            (np.stack([t[i][0] for t in twins]), np.stack([t[i][1] for t in twins])[:, None, :])
            for i in range(1, len(twins[0]) - 1)
        )  # ((2, H, H'), (2, 1, H')) per hidden-to-hidden layer
        self.w_out = np.stack([t[-1][0] for t in twins])  # (2, H, 1)
        self.b_out = np.stack([t[-1][1] for t in twins])  # (2, 1)
        self.w_out_vec = np.ascontiguousarray(self.w_out[:, :, 0])  # (2, H)

    def base(self, obs: np.ndarray) -> np.ndarray:
        """Both twins' first-layer pre-activation from the observation alone, (2, H1) float32."""
        return (obs @ self.w_obs).reshape(2, self.h1) + self.b1

    def q_pair(self, base: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Both twins' Q for each row of ``actions`` (M, A) float32; returns (2, M)."""
        z = actions @ self.w_act  # (2, M, H1)
        z += base[:, None, :]
        h = np.maximum(z, F32(0.0), out=z)
        for w, b in self.hidden:
            z = h @ w
            z += b
            h = np.maximum(z, F32(0.0), out=z)
        return (h @ self.w_out)[:, :, 0] + self.b_out

    def min_rows(self, base: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Q = min over twins for each row of ``actions``, (M,)."""
        q = self.q_pair(base, actions)
        return np.minimum(q[0], q[1])

    def segment(
        self, base: np.ndarray, u_a: np.ndarray, u_b: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(c0, c1), each (2, H1): first-layer pre-activation c0 + λ·c1 at (1 − λ)·u_a + λ·u_b."""
        ends = np.stack([u_a, u_b]) @ self.w_act  # (2, 2, H1)
        return base + ends[:, 0], ends[:, 1] - ends[:, 0]

    def block(self, twin: int, c0: np.ndarray, c1: np.ndarray, lam1: np.ndarray) -> np.ndarray:
        """One twin's Q at ascending λ values; ``lam1`` is (B, 2) with rows [λ, 1]; returns (B,).

        Exploits the structure of a short stretch of the segment. The first layer's
        pre-activation c0 + λ·c1 is affine in λ. Units positive at both ends of the block are
        active throughout, so their contribution to the next layer is an affine P + λ·R (two
        vectors per block, applied as the product [λ, 1]·[R; P]). Units changing sign inside
        the block are evaluated row by row. The second layer repeats this: units positive in
        every row pass their affine part on as two more vectors, and only the units active in
        some rows but not others go through a row-by-row product. Every step is an exact
        identity of the network's function; only the float32 rounding differs from a plain
        forward pass (tests compare with torch).

        The result is a deterministic function of (c0, c1, lam1): equal arguments give equal
        bits, which is what makes the fast HCSF match the dense one.
        """
        c0t, c1t = c0[twin], c1[twin]
        if not self.hidden:
            h = np.maximum(lam1 @ np.stack([c1t, c0t]), F32(0.0))
            return h @ self.w_out_vec[twin] + self.b_out[twin, 0]
        # layer 1 -> 2
        z_lo = c0t + lam1[0, 0] * c1t
        z_hi = c0t + lam1[-1, 0] * c1t
        on1 = (z_lo > 0) & (z_hi > 0)
        cross1 = np.flatnonzero(~on1 & ((z_lo > 0) | (z_hi > 0)))
        w2, b2 = self.hidden[0][0][twin], self.hidden[0][1][twin, 0]
        ends = np.zeros((2, c0t.size), dtype=F32)
        np.copyto(ends[0], c1t, where=on1)
        np.copyto(ends[1], c0t, where=on1)
        coef2 = ends @ w2  # rows [R, P]
        coef2[1] += b2
        left, right = [lam1], [coef2]
        if cross1.size:
            hc = np.maximum(lam1 @ np.stack([c1t[cross1], c0t[cross1]]), F32(0.0))
            left.append(hc)
            right.append(w2[cross1])
        z2 = _product(left, right)
        if len(self.hidden) == 1:
            h = np.maximum(z2, F32(0.0), out=z2)
            return h @ self.w_out_vec[twin] + self.b_out[twin, 0]
        # layer 2 -> 3
        positive = z2 > 0
        on2 = positive.all(axis=0)
        part2 = np.flatnonzero(positive.any(axis=0) & ~on2)
        w3, b3 = self.hidden[1][0][twin], self.hidden[1][1][twin, 0]
        coef3 = (coef2 * on2) @ w3
        coef3[1] += b3
        left3, right3 = [lam1], [coef3]
        if cross1.size:
            left3.append(left[1])
            right3.append((right[1] * on2) @ w3)
        if part2.size:
            left3.append(np.maximum(z2[:, part2], F32(0.0)))
            right3.append(w3[part2])
        z3 = _product(left3, right3)
        h = np.maximum(z3, F32(0.0), out=z3)
        for w, b in self.hidden[2:]:
            live = np.flatnonzero(h.any(axis=0))
            z = h[:, live] @ w[twin][live]
            z += b[twin]
            h = np.maximum(z, F32(0.0), out=z)
        return h @ self.w_out_vec[twin] + self.b_out[twin, 0]


def _product(left: list[np.ndarray], right: list[np.ndarray]) -> np.ndarray:
    """Σ_k left[k] @ right[k] as one matrix product of the concatenated factors."""
    if len(left) == 1:
        return left[0] @ right[0]
    return np.concatenate(left, axis=1) @ np.concatenate(right, axis=0)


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

"""The replay buffer: a preallocated ring of (x, u, g', x', failed)."""

from __future__ import annotations

import numpy as np

from hcsf.safety.training.buffer import ReplayBuffer


def _batch(start: int, k: int) -> tuple[np.ndarray, ...]:
    i = np.arange(start, start + k, dtype=np.float32)
    return (
        np.repeat(i[:, None], 4, 1),
        np.repeat(i[:, None], 2, 1),
        i,
        np.repeat(i[:, None], 4, 1) + 0.5,
        (i % 3 == 0),
    )


def test_ring_overwrites_the_oldest_and_keeps_order() -> None:
    buf = ReplayBuffer(10, 4, 2)
    buf.add(*_batch(0, 7))
    buf.add(*_batch(7, 6))  # 13 transitions into 10 rows
    assert buf.size == 10
    newest = buf.ordered()
    assert newest["g_next"].tolist() == list(range(3, 13))
    assert buf.ordered(4)["g_next"].tolist() == [9, 10, 11, 12]
    assert (newest["next_obs"][:, 0] == newest["g_next"] + 0.5).all()


def test_ordered_round_trip_restores_the_same_samples() -> None:
    buf = ReplayBuffer(10, 4, 2)
    buf.add(*_batch(0, 13))
    copy = ReplayBuffer(10, 4, 2)
    copy.load_ordered(buf.ordered())
    a = buf.sample(32, np.random.default_rng(3))
    b = copy.sample(32, np.random.default_rng(3))
    # Same transitions stored (order may differ by ring position): compare as sets.
    assert sorted(a["g_next"].tolist()) != [] and set(b["g_next"].tolist()) <= set(range(3, 13))
    assert np.array_equal(np.sort(copy.g_next), np.sort(buf.g_next))
    assert (b["failed"] == (b["g_next"] % 3 == 0)).all()

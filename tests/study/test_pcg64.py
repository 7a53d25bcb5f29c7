"""The allocation draw computed without NumPy is NumPy's, bit for bit."""

from __future__ import annotations

import random

import numpy as np
import pytest

from hcsf.study.pcg64 import first_random
from hcsf.study.randomization import draw_for


def test_first_random_is_numpys_default_rng_for_any_entropy():
    rng = random.Random(20261216)
    cases = [[0], [0, 0], [5], [1, 2], [2**31 - 1, 82], [2**64 + 3, 7], [2**200, 1, 2, 3, 4, 5]]
    cases += [[rng.getrandbits(rng.choice([8, 31, 32, 33, 63, 64])), rng.randrange(10**6)]
              for _ in range(3000)]  # fmt: skip
    for entropy in cases:
        assert first_random(entropy) == float(np.random.default_rng(entropy).random()), entropy


def test_allocation_draws_are_unchanged():
    """Stored allocations replay: every draw of a study seed is still NumPy's."""
    for seed in (0, 7, 1_234_567, 2**31 - 1):
        for k in range(200):
            assert draw_for(seed, k) == float(np.random.default_rng([seed, k]).random())


def test_negative_entropy_is_refused_like_numpy():
    with pytest.raises(ValueError, match="non-negative"):
        first_random([-1])
    with pytest.raises(ValueError, match="non-negative"):
        np.random.default_rng([-1])

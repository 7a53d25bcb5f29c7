"""Allocation algorithms: Pocock–Simon minimization with a biased coin, and stratified permuted blocks.

Both are pure functions of the allocation history, the new participant's skill
and one uniform draw, so an allocation can be replayed and audited from the
stored seed. The draw for the k-th allocation of a study is `draw_for(seed, k)`:
fixed by the secret seed and the position, independent of anything an
experimenter can see beforehand.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

MINIMIZATION_VERSION = "1"
PERMUTED_BLOCK_VERSION = "1"
SKILL_LEVELS = (1, 2, 3, 4, 5)
STRATUM_WEIGHT = 1.0
"""Weight of the imbalance within the new participant's skill level."""
TOTAL_WEIGHT = 0.5
"""Weight of the imbalance of overall group sizes."""


@dataclass(frozen=True)
class Allocation:
    """One allocation: the arm, the probability it had, and what the decision saw."""

    arm: str
    probability: float
    draw: float
    imbalance: dict[str, float]
    probabilities: dict[str, float]


def draw_for(seed: int, sequence: int) -> float:
    """The uniform draw in [0, 1) used for allocation number `sequence` of a study seeded `seed`."""
    return float(np.random.default_rng([seed, sequence]).random())


def _pick(arms: Sequence[str], probabilities: dict[str, float], draw: float) -> str:
    edge = 0.0
    for arm in arms:
        edge += probabilities[arm]
        if draw < edge:
            return arm
    return arms[-1]


def _range(counts: dict[str, int]) -> int:
    return max(counts.values()) - min(counts.values())


def minimization(
    arms: Sequence[str],
    history: Sequence[tuple[str, int]],
    skill: int,
    draw: float,
    p_best: float = 0.8,
) -> Allocation:
    """Pocock–Simon minimization on skill level, with the overall group size as a second factor.

    For each arm, the imbalance if the new participant joined it is
    STRATUM_WEIGHT · range of counts within their skill level
    + TOTAL_WEIGHT · range of the group sizes. The least-imbalanced arms share
    probability `p_best`, the others share the rest; if all tie, each gets 1/k.

    Examples
    --------
    >>> minimization(["a", "b", "c"], [("a", 2), ("b", 2)], skill=2, draw=0.5).arm
    'c'
    """
    totals = {a: 0 for a in arms}
    stratum = {a: 0 for a in arms}
    for arm, level in history:
        totals[arm] += 1
        if level == skill:
            stratum[arm] += 1
    imbalance: dict[str, float] = {}
    for arm in arms:
        s, t = dict(stratum), dict(totals)
        s[arm] += 1
        t[arm] += 1
        imbalance[arm] = STRATUM_WEIGHT * _range(s) + TOTAL_WEIGHT * _range(t)
    best = min(imbalance.values())
    winners = [a for a in arms if imbalance[a] == best]
    if len(winners) == len(arms):
        probabilities = {a: 1.0 / len(arms) for a in arms}
    else:
        losers = len(arms) - len(winners)
        probabilities = {
            a: p_best / len(winners) if a in winners else (1.0 - p_best) / losers for a in arms
        }
    arm = _pick(arms, probabilities, draw)
    return Allocation(arm, probabilities[arm], draw, imbalance, probabilities)


def permuted_block(
    arms: Sequence[str],
    history: Sequence[tuple[str, int]],
    skill: int,
    draw: float,
    block_size: int = 6,
) -> Allocation:
    """Stratified permuted-block randomization: within each skill level, blocks of `block_size`.

    The open block of the participant's stratum holds each arm block_size/k times; the arm is
    drawn uniformly among the places still free in it (equivalent to a random permutation of
    the block revealed one place at a time).
    """
    if block_size % len(arms):
        raise ValueError(f"block size {block_size} is not a multiple of {len(arms)} arms")
    in_stratum = [arm for arm, level in history if level == skill]
    used = len(in_stratum) % block_size
    block = in_stratum[len(in_stratum) - used :]
    per_arm = block_size // len(arms)
    free = {a: per_arm - block.count(a) for a in arms}
    remaining = sum(free.values())
    probabilities = {a: free[a] / remaining for a in arms}
    arm = _pick(arms, probabilities, draw)
    imbalance = {a: float(in_stratum.count(a)) for a in arms}
    return Allocation(arm, probabilities[arm], draw, imbalance, probabilities)


ALGORITHMS = {
    "minimization": (minimization, MINIMIZATION_VERSION),
    "permuted_block": (permuted_block, PERMUTED_BLOCK_VERSION),
}


def allocate(
    method: str,
    arms: Sequence[str],
    history: Sequence[tuple[str, int]],
    skill: int,
    draw: float,
    *,
    p_best: float = 0.8,
    block_size: int = 6,
) -> Allocation:
    """Dispatch to the named algorithm with its parameters."""
    if method == "minimization":
        return minimization(arms, history, skill, draw, p_best)
    if method == "permuted_block":
        return permuted_block(arms, history, skill, draw, block_size)
    raise ValueError(f"unknown allocation method {method!r}")

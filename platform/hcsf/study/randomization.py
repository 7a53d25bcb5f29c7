"""Allocation algorithms: capped Pocock–Simon minimization with a biased coin; stratified permuted blocks.

Both are pure functions of the allocation history, the new participant's skill
and one uniform draw, so an allocation can be replayed and audited from the
stored seed. The draw for the k-th allocation of a study is `draw_for(seed, k)`:
fixed by the secret seed and the position, independent of anything an
experimenter can see beforehand.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from hcsf.study.pcg64 import first_random

MINIMIZATION_VERSION = "2"
"""Version 2: when the caps block every arm, fall back to the arms that keep the size cap
(or, after an override broke it, to those that narrow the size range most). Version 1 fell
back to all arms, which could break the size cap; stored version-1 allocations replay under
their own rule."""
MINIMIZATION_VERSIONS = ("1", "2")
PERMUTED_BLOCK_VERSION = "1"
SKILL_LEVELS = (1, 2, 3, 4, 5)
STRATUM_WEIGHT = 1.0
"""Weight of the count imbalance within the new participant's skill level."""
SIZE_WEIGHT = 1.0
"""Weight of the imbalance of overall group sizes."""
MEAN_WEIGHT = 10.0
"""Weight of the range of group mean skill (one skill level ≈ ten participants' worth)."""
PRIOR_MEAN_SKILL = 2.2
"""Stands in for the mean skill of a still-empty group."""


@dataclass(frozen=True)
class Allocation:
    """One allocation: the arm, the probability it had, and what the decision saw."""

    arm: str
    probability: float
    draw: float
    imbalance: dict[str, float]
    probabilities: dict[str, float]


@dataclass(frozen=True)
class Caps:
    """The big-stick bounds of minimization: arms that would break them are not drawn.

    An arm is excluded when joining it would make the range of group sizes exceed
    `size`, or, once every group holds at least `after` participants, the range of
    group mean skill exceed `mean_skill`. When every arm is excluded, the size cap
    alone decides: the arms that keep it (the smallest group always does, unless an
    override broke the cap; then the arms that narrow the size range most).
    """

    size: int = 2
    mean_skill: float = 0.10
    after: int = 8


def draw_for(seed: int, sequence: int) -> float:
    """The uniform draw in [0, 1) used for allocation number `sequence` of a study seeded `seed`:
    ``numpy.random.default_rng([seed, sequence]).random()``, computed without NumPy (`pcg64`)."""
    return first_random((seed, sequence))


def _pick(arms: Sequence[str], probabilities: dict[str, float], draw: float) -> str:
    edge = 0.0
    for arm in arms:
        edge += probabilities[arm]
        if draw < edge:
            return arm
    return [a for a in arms if probabilities[a] > 0][-1]


def _range(values) -> float:
    values = list(values)
    return max(values) - min(values)


def minimization(
    arms: Sequence[str],
    history: Sequence[tuple[str, int]],
    skill: int,
    draw: float,
    p_best: float = 0.8,
    caps: Caps = Caps(),
    version: str = MINIMIZATION_VERSION,
) -> Allocation:
    """Pocock–Simon minimization on skill with a biased coin and big-stick caps.

    For each arm, the imbalance if the new participant joined it is
    STRATUM_WEIGHT · range of counts within their skill level
    + SIZE_WEIGHT · range of group sizes + MEAN_WEIGHT · range of group mean skill.
    Among the arms the caps allow, the least-imbalanced share probability `p_best`
    and the others share the rest; when all allowed arms tie, each gets an equal share.
    The caps make the final groups meet the paper's balance (sizes 25–29, mean skill
    within 0.15) in nearly every recruitment, where the plain biased coin drifts.
    `version` selects the fallback when the caps block every arm (see MINIMIZATION_VERSION);
    only replays of stored allocations pass an older one.

    Examples
    --------
    >>> minimization(["a", "b", "c"], [("a", 2), ("b", 2)], skill=2, draw=0.5).arm
    'c'
    """
    sizes = dict.fromkeys(arms, 0)
    stratum = dict.fromkeys(arms, 0)
    sums = dict.fromkeys(arms, 0.0)
    for arm, level in history:
        sizes[arm] += 1
        sums[arm] += level
        stratum[arm] += level == skill
    if version not in MINIMIZATION_VERSIONS:
        raise ValueError(f"unknown minimization version {version!r}")
    imbalance: dict[str, float] = {}
    allowed: list[str] = []
    size_ok: list[str] = []
    size_after: dict[str, int] = {}
    for arm in arms:
        n = {a: sizes[a] + (a == arm) for a in arms}
        total = {a: sums[a] + (skill if a == arm else 0) for a in arms}
        means = [total[a] / n[a] if n[a] else PRIOR_MEAN_SKILL for a in arms]
        in_stratum = [stratum[a] + (a == arm) for a in arms]
        size_range, mean_range = _range(n.values()), _range(means)
        imbalance[arm] = (
            STRATUM_WEIGHT * _range(in_stratum)
            + SIZE_WEIGHT * size_range
            + MEAN_WEIGHT * mean_range
        )
        mean_ok = min(n.values()) < caps.after or mean_range <= caps.mean_skill
        size_after[arm] = size_range
        if size_range <= caps.size:
            size_ok.append(arm)
            if mean_ok:
                allowed.append(arm)
    narrowest = [a for a in arms if size_after[a] == min(size_after.values())]
    fallback = list(arms) if version == "1" else size_ok or narrowest
    candidates = allowed or fallback
    best = min(imbalance[a] for a in candidates)
    winners = [a for a in candidates if imbalance[a] == best]
    others = [a for a in candidates if a not in winners]
    probabilities = {}
    for arm in arms:
        if arm in winners:
            probabilities[arm] = (p_best if others else 1.0) / len(winners)
        elif arm in others:
            probabilities[arm] = (1.0 - p_best) / len(others)
        else:
            probabilities[arm] = 0.0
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
    caps: Caps = Caps(),
    block_size: int = 6,
    version: str | None = None,
) -> Allocation:
    """Dispatch to the named algorithm with its parameters; `version` (default: current) replays."""
    if method == "minimization":
        return minimization(
            arms, history, skill, draw, p_best, caps, version or MINIMIZATION_VERSION
        )
    if method == "permuted_block":
        if version not in (None, PERMUTED_BLOCK_VERSION):
            raise ValueError(f"unknown permuted_block version {version!r}")
        return permuted_block(arms, history, skill, draw, block_size)
    raise ValueError(f"unknown allocation method {method!r}")

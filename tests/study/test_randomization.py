"""Allocation algorithms: minimization balances skill and size; both replay from their draws."""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.study.randomization import allocate, draw_for, minimization, permuted_block

ARMS = ("hcsf", "lrsf", "unassisted")


def recruit(method: str, skills, seed: int, **kwargs) -> list[tuple[str, int]]:
    history: list[tuple[str, int]] = []
    for k, skill in enumerate(skills):
        history.append(
            (allocate(method, ARMS, history, skill, draw_for(seed, k), **kwargs).arm, skill)
        )
    return history


def test_the_least_imbalanced_arm_gets_p_best():
    history = [("hcsf", 2), ("lrsf", 2)]
    result = minimization(ARMS, history, skill=2, draw=0.0)
    assert result.probabilities == pytest.approx({"hcsf": 0.1, "lrsf": 0.1, "unassisted": 0.8})
    assert min(result.imbalance, key=result.imbalance.get) == "unassisted"
    assert minimization(ARMS, history, skill=2, draw=0.05).arm == "hcsf"  # the coin's 20%
    assert minimization(ARMS, history, skill=2, draw=0.5).arm == "unassisted"


def test_ties_share_probability_and_all_ties_are_uniform():
    first = minimization(ARMS, [], skill=3, draw=0.99)
    assert first.probabilities == pytest.approx(dict.fromkeys(ARMS, 1 / 3))
    two_best = minimization(ARMS, [("hcsf", 3)], skill=3, draw=0.0)
    assert two_best.probabilities == pytest.approx({"hcsf": 0.2, "lrsf": 0.4, "unassisted": 0.4})


def test_probabilities_always_sum_to_one_and_the_draw_is_kept():
    rng = np.random.default_rng(1)
    history: list[tuple[str, int]] = []
    for _ in range(60):
        skill = int(rng.integers(1, 6))
        draw = float(rng.random())
        for result in (
            minimization(ARMS, history, skill, draw),
            permuted_block(ARMS, history, skill, draw),
        ):
            assert sum(result.probabilities.values()) == pytest.approx(1.0)
            assert result.draw == draw and result.probability == result.probabilities[result.arm]
        history.append((result.arm, skill))


def test_draws_are_fixed_by_seed_and_position():
    assert draw_for(7, 3) == draw_for(7, 3)
    assert len({draw_for(7, k) for k in range(100)}) == 100
    assert draw_for(7, 0) != draw_for(8, 0)


@pytest.mark.parametrize("method", ["minimization", "permuted_block"])
def test_recruitment_replays_exactly_from_the_seed(method):
    skills = np.random.default_rng(3).integers(1, 6, size=83).tolist()
    assert recruit(method, skills, seed=42) == recruit(method, skills, seed=42)
    assert recruit(method, skills, seed=42) != recruit(method, skills, seed=43)


def test_minimization_keeps_83_participants_balanced():
    rng = np.random.default_rng(0)
    skills = np.clip(np.rint(rng.normal(2.2, 0.7, size=83)), 1, 5).astype(int).tolist()
    history = recruit("minimization", skills, seed=11)
    sizes = {a: sum(1 for arm, _ in history if arm == a) for a in ARMS}
    means = {a: np.mean([s for arm, s in history if arm == a]) for a in ARMS}
    assert max(sizes.values()) - min(sizes.values()) <= 3
    assert max(means.values()) - min(means.values()) <= 0.15


def blocked_history() -> list[tuple[str, int]]:
    """Groups of 10, 10 and 8 of skill 2: a skill-5 participant breaks a cap in every arm."""
    return [("hcsf", 2)] * 10 + [("lrsf", 2)] * 10 + [("unassisted", 2)] * 8


def test_when_the_caps_block_every_arm_the_size_cap_still_decides():
    result = minimization(ARMS, blocked_history(), skill=5, draw=0.0)
    assert result.probabilities == {"hcsf": 0.0, "lrsf": 0.0, "unassisted": 1.0}
    # Version 1 (kept for replaying stored allocations) opened every arm, past the size cap.
    old = minimization(ARMS, blocked_history(), skill=5, draw=0.0, version="1")
    assert old.arm == "hcsf" and old.probabilities["hcsf"] > 0


def test_after_an_override_breaks_the_size_cap_the_smallest_group_fills_first():
    # An override moved a participant: groups of 4, 2 and 0, a range no arm can keep.
    history = [("hcsf", 2)] * 4 + [("lrsf", 2)] * 2
    result = minimization(ARMS, history, skill=2, draw=0.99)
    assert result.probabilities == {"hcsf": 0.0, "lrsf": 0.0, "unassisted": 1.0}


def test_the_size_cap_holds_through_every_recruitment():
    broken = {"1": 0, "2": 0}
    for seed in range(100):
        skills = np.clip(np.rint(np.random.default_rng(seed).normal(2.2, 0.9, 30)), 1, 5)
        for version in broken:
            history: list[tuple[str, int]] = []
            for k, skill in enumerate(skills.astype(int).tolist()):
                draw = draw_for(seed, k)
                arm = allocate("minimization", ARMS, history, skill, draw, version=version).arm
                history.append((arm, skill))
                sizes = [sum(1 for a, _ in history if a == arm) for arm in ARMS]
                if max(sizes) - min(sizes) > 2:
                    broken[version] += 1
                    break
    assert broken["2"] == 0
    assert broken["1"] > 10  # the defect version 2 fixes


def test_an_unknown_algorithm_version_is_refused():
    with pytest.raises(ValueError, match="unknown minimization version '9'"):
        allocate("minimization", ARMS, [], 2, 0.5, version="9")
    with pytest.raises(ValueError, match="unknown permuted_block version '2'"):
        allocate("permuted_block", ARMS, [], 2, 0.5, version="2")


def test_permuted_blocks_fill_each_block_evenly():
    history = recruit("permuted_block", [2] * 12, seed=5, block_size=6)
    for block in (history[:6], history[6:]):
        assert sorted(arm for arm, _ in block) == sorted(ARMS * 2)


def test_a_block_size_that_does_not_fit_the_arms_is_refused():
    with pytest.raises(ValueError, match="not a multiple of 3 arms"):
        permuted_block(ARMS, [], 2, 0.5, block_size=4)

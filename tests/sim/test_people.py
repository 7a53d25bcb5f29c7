"""The people driver family: a validated mix per skill, errors that build over seconds, and
today's synthetic drivers left bit for bit as they were."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from hcsf.sim.controls import increment_from_absolute
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.drivers import SyntheticDriver
from hcsf.sim.people import (
    CORNER_KINDS,
    LATE_BRAKE,
    MIX_SKILLS,
    DriverMixError,
    PeopleDriver,
    PeopleMix,
    load_driver_mix,
    make_novice,
    parse_driver_mix,
)
from hcsf.sim.track import Track

#: sha256 of SyntheticDriver's actions in `_synthetic_digest`, computed on the code before
#: issue 32 (commit af6c728): the family's hook must leave today's drivers' steps unchanged.
SYNTHETIC_DIGEST = "0681218561cdffb50b41b706555c3b1433a9164401d93ed210a8323eab2f1ddc"


def _synthetic_digest(ring: Track) -> str:
    """Actions of skill-1 and skill-3 synthetic drivers (3 cars, two sharing a persona)."""
    h = hashlib.sha256()
    for skill in (1, 3):
        core = BatchedRaceCore(ring, 3, CoreConfig(max_episode_steps=None), seed=4)
        core.reset(seed=4)
        driver = SyntheticDriver(
            core.line, skill, n_cars=3, session=1, seed=105, personas=[0, 1, 0]
        )
        for _ in range(450):
            a = increment_from_absolute(driver.act(core.view()), core.controls[:3])
            h.update(a.tobytes())
            core.step(a)
    return h.hexdigest()


@pytest.mark.slow  # 900 batched ticks
def test_todays_synthetic_drivers_drive_bit_for_bit_as_before(ring: Track) -> None:
    assert _synthetic_digest(ring) == SYNTHETIC_DIGEST


def test_the_packaged_mix_covers_every_skill_and_sums_to_one() -> None:
    mixes = load_driver_mix()
    assert sorted(mixes) == list(MIX_SKILLS)
    for mix in mixes.values():
        assert sum(mix.corners) == pytest.approx(1.0)
    # novices err more often than experienced drivers
    clean = [mixes[k].share("clean") for k in MIX_SKILLS]
    assert clean == sorted(clean) and clean[0] < 0.5


FULL = "".join(f"[skill.{k}]\ncorners = {{ clean = 1.0 }}\n" for k in (2, 3, 4, 5))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[skill.1]\ncorners = { clean = 0.6, hot_entry = 0.3 }\n" + FULL,
         "skill 1's corner mix sums to 0.9, not 1"),
        ("[skill.1]\ncorners = { clean = 1.0 }\n", "skill 2 has no mix"),
        ("[skill.1]\nslip_noise = 0.5\n" + FULL, "skill 1 has no corners mix"),
        ("[skill.1]\ncorners = { clean = 0.5, spin = 0.5 }\n" + FULL,
         "skill 1 names unknown corner kind(s) ['spin']"),
        ("[skill.1]\ncorners = { clean = 1.0 }\n[skill.9]\ncorners = { clean = 1.0 }\n" + FULL,
         "skill(s) ['9'] are not levels"),
        ("[skill.1]\ncorners = { clean = 1.0 }\nhand_rate = 0\n" + FULL,
         "skill 1's hand_rate must be a number in [0.5, 10]"),
        ("skill = [", "not valid TOML"),
    ],
)  # fmt: skip
def test_a_mix_that_cannot_be_used_is_named_in_one_line(text: str, message: str) -> None:
    with pytest.raises(DriverMixError) as caught:
        parse_driver_mix(text, "mix.toml")
    assert message in str(caught.value) and "\n" not in str(caught.value)
    assert str(caught.value).startswith("mix.toml: ")


def test_an_unreadable_mix_file_is_named(tmp_path) -> None:
    with pytest.raises(DriverMixError, match=r"nope\.toml: cannot be read"):
        load_driver_mix(tmp_path / "nope.toml")


def _drive(ring: Track, driver: SyntheticDriver, ticks: int) -> tuple[np.ndarray, np.ndarray]:
    """Actions and speeds of the driver's cars for ``ticks`` ticks from the same start."""
    n = driver.n
    core = BatchedRaceCore(ring, n, CoreConfig(max_episode_steps=None), seed=2)
    core.reset(seed=2)
    driver.reset()
    actions, speeds = [], []
    for _ in range(ticks):
        a = increment_from_absolute(driver.act(core.view()), core.controls[:n])
        actions.append(a)
        core.step(a)
        speeds.append(core.view().speed.copy())
    return np.array(actions), np.array(speeds)


def _only(kind: str) -> PeopleMix:
    """A mix approaching every corner as ``kind``, without wobble."""
    return PeopleMix(tuple(float(k == kind) for k in CORNER_KINDS), slip_noise=0.0, severity=1.0)


@pytest.mark.slow  # 900 batched ticks, twice
def test_a_late_light_braker_carries_more_speed_into_the_first_corner(ring: Track) -> None:
    clean = PeopleDriver(_make_line(ring), 1, n_cars=2, seed=3, mix=_only("clean"))
    late = PeopleDriver(_make_line(ring), 1, n_cars=2, seed=3, mix=_only("late_brake"))
    _, v_clean = _drive(ring, clean, 900)
    _, v_late = _drive(ring, late, 900)
    assert (late.corner_kind == LATE_BRAKE).all()
    # the same straight, then a braking zone: the late braker is faster through it
    assert v_late.max() >= v_clean.max() - 1e-9
    assert (v_late - v_clean).max() > 3.0


def _make_line(ring: Track):
    return BatchedRaceCore(ring, 1, CoreConfig(), seed=0).line


def test_people_are_seeded_and_personas_share_their_errors(ring: Track) -> None:
    line = _make_line(ring)
    a = PeopleDriver(line, 1, n_cars=3, seed=9, personas=[0, 1, 0])
    b = PeopleDriver(line, 1, n_cars=3, seed=9, personas=[0, 1, 0])
    acts_a, _ = _drive(ring, a, 45)
    acts_b, _ = _drive(ring, b, 45)
    np.testing.assert_array_equal(acts_a, acts_b)
    # cars 0 and 2 are one person: a corner begun on the same tick goes wrong the same way
    a._was_braking[:] = False
    for _ in range(20):
        a._draw_corner(np.ones(3, bool))
        a._was_braking[:] = False
        assert a.corner_kind[0] == a.corner_kind[2] and a.error_size[0] == a.error_size[2]


def test_make_novice_refuses_an_unknown_family(ring: Track) -> None:
    with pytest.raises(ValueError, match="novice family must be one of synthetic, people"):
        make_novice("robots", _make_line(ring), 1)


def test_make_novice_builds_each_family(ring: Track) -> None:
    line = _make_line(ring)
    today = make_novice("synthetic", line, 2, n_cars=2, seed=1)
    people = make_novice("people", line, 2, n_cars=2, seed=1)
    assert type(today) is SyntheticDriver
    assert isinstance(people, PeopleDriver) and people.mix == load_driver_mix()[2]

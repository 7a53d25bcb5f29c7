"""The sign checks of ``hcsf.rig.ac_signs`` against the real plugin and a car its controls drive.

The stand-in's ``DrivenCar`` (tests/rig/ac_game/game.py) turns as the stand-in assumes the
game does: every check passes. A game whose steering is bound the other way fails ``steer``.
"""

from __future__ import annotations

import pytest

from hcsf.rig import AssettoCorsaRig
from hcsf.rig.ac_signs import checks, drive, run
from tests.rig.conftest import on_ring


@pytest.mark.slow
def test_every_sign_check_passes_on_the_stand_in(make_plugin, ring, capsys) -> None:
    points = [[float(x), float(y)] for x, y in zip(ring.x[::4], ring.y[::4], strict=True)]
    plugin = make_plugin(ego={**on_ring(ring), "driven": True, "speed": 0.0}, fast_lane=points)
    code = run(plugin.config())  # what `python -m hcsf.rig.ac_signs` runs, on the test's ports
    out = capsys.readouterr().out.splitlines()
    assert code == 0, out
    assert [line.split(":")[0] for line in out] == [
        "ok   steer", "ok   heading", "ok   forward", "ok   lateral accel",
        "ok   longitudinal accel",
    ]  # fmt: skip


@pytest.mark.slow
def test_a_game_that_steers_the_other_way_fails_the_steer_check(make_plugin, ring) -> None:
    plugin = make_plugin(ego={**on_ring(ring), "driven": True, "speed": 0.0, "steer_sign": -1})
    with AssettoCorsaRig(plugin.config(), track=ring) as rig:
        results = {c.name: c for c in checks(drive(rig))}
    assert not results["steer"].ok and "want + then -" in results["steer"].detail
    assert results["heading"].ok and results["forward"].ok  # the rest of the game is as assumed

"""Controls reach the game: the adapter's replies applied by the real plugin's server-side vJoy.

The plugin (assetto_corsa_gym's ``plugin/sensors_par``, unmodified, from ../shared) runs with
the config lines docs/rig.md has a lab set (``vjoy_executed_by_server = True``,
``sampling_freq = 100``); its ``vjoy_linux`` writes each control to the stand-in event device
(tests/rig/ac_game/event_device.py), which logs every one it applied.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from hcsf.rig import AssettoCorsaRig, RigNotResponding, RigProtocolError
from hcsf.rig import ac_messages as msg
from hcsf.rig.assetto import RELEASED
from tests.rig.ac_plugin import STOCK, PluginProcess

RESOLUTION = (
    1e-4  # the plugin truncates twice to int axes (2/32768 + 1/32767): what a control may lose
)


def connect(plugin: PluginProcess, ring) -> AssettoCorsaRig:
    return AssettoCorsaRig(plugin.config(), track=ring)


def applied_after(plugin: PluginProcess, count: int, within: float = 3.0) -> list[dict]:
    """The plugin's applied controls once there are ``count`` of them (or what came in time)."""
    deadline = time.monotonic() + within
    while len(got := plugin.controls()) < count and time.monotonic() < deadline:
        time.sleep(0.05)
    return got


def as_client_sends(c: np.ndarray) -> tuple[float, float, float]:
    """The platform's [steer, throttle, brake] as the plugin's client sends it (steer + = right)."""
    return (-float(c[0]), float(c[1]), float(c[2]))


@pytest.mark.slow
def test_every_ticks_control_is_applied_by_the_plugin(make_plugin, ring) -> None:
    plugin = make_plugin()
    sent = []
    with connect(plugin, ring) as rig:
        for k in range(75):  # 3 s at 25 Hz: left then right, throttle then brake (rate-limited)
            rig.observe()
            left = 1.0 if k < 30 else -1.0
            rig.apply([left, 1.0 if k < 40 else -1.0, -1.0 if k < 40 else 1.0])
            sent.append(as_client_sends(rig._controls))
        rig.observe()  # the state after the last control: it reports the plugin's sync errors
        c = rig.counters
        assert (c.controls_sent, c.controls_withheld, c.out_of_sync) == (75, 0, 0)
    applied = applied_after(plugin, 76)
    assert len(applied) == 76  # every tick's control, and the release at close
    for want, got in zip(sent, applied, strict=False):
        assert (got["steer"], got["throttle"], got["brake"]) == pytest.approx(want, abs=RESOLUTION)
    last = applied[-1]
    assert (last["steer"], last["throttle"], last["brake"]) == pytest.approx(
        as_client_sends(np.array(RELEASED)), abs=RESOLUTION
    )
    assert min(g["steer"] for g in applied) < -0.2 < 0.2 < max(g["steer"] for g in applied)


def test_the_left_lock_reaches_the_game_as_its_left(make_plugin, ring) -> None:
    plugin = make_plugin()
    with connect(plugin, ring) as rig:
        for _ in range(20):  # +1 is full lock left on the platform: the rate limit gets there
            rig.observe()
            rig.apply([1.0, 0.0, 0.0])
        assert rig._controls[0] == pytest.approx(1.0)
        n = rig.counters.controls_sent
    applied = applied_after(plugin, n + 1)
    assert len(applied) == n + 1  # each tick's control, then the release at close
    got = applied[n - 1]
    assert got["steer"] == pytest.approx(-1.0, abs=RESOLUTION)  # the client's -1: full left


def test_a_plugin_that_ignores_controls_is_refused_naming_the_lines(make_plugin, ring) -> None:
    plugin = make_plugin(config=STOCK)  # config.py as shipped: the client drives a local vJoy
    with pytest.raises(RigProtocolError) as refused:
        connect(plugin, ring)
    line = str(refused.value)
    assert "\n" not in line
    assert line.startswith("the plugin ignores controls (vjoy_executed_by_server is False)")
    assert "vjoy_executed_by_server = True and sampling_freq = 100 in " in line
    assert "apps/python/sensors_par/config.py" in line and "docs/rig.md" in line


def test_server_side_vjoy_at_another_frame_rate_is_refused(make_plugin, ring) -> None:
    plugin = make_plugin(config={"vjoy_executed_by_server": True, "sampling_freq": 50})
    with pytest.raises(RigProtocolError, match=r"sampling_freq 50, which its server-side vJoy"):
        connect(plugin, ring)


@pytest.mark.slow
def test_controls_are_withheld_while_the_plugin_is_down_and_resume_after(make_plugin, ring):
    plugin = make_plugin()
    with connect(plugin, ring) as rig:
        rig.observe()
        rig.apply([0.0, 0.5, -1.0])
        plugin.kill()
        with pytest.raises(RigNotResponding):
            rig.observe()
        rig.apply([0.0, 0.5, -1.0])  # the runner pauses instead; a stray apply sends nothing
        assert rig.counters.controls_withheld == 1
        plugin.start()
        deadline = time.monotonic() + 15
        while True:
            try:
                rig.observe()
                break
            except RigNotResponding:
                assert time.monotonic() < deadline
        before = len(plugin.controls())
        for _ in range(25):
            rig.apply([0.2, 0.5, -1.0])
            rig.observe()
        assert rig.counters.resumes == 1 and rig.counters.out_of_sync == 0
        assert len(plugin.controls()) - before == 25  # the restarted plugin applies them
        assert "An error occurred" not in plugin.log()  # its ego thread never tripped


def test_a_control_reply_carries_every_key_the_plugin_reads() -> None:
    reply = json.loads(msg.control_reply((0.25, 1.0, -1.0), 17))
    assert reply == {
        "steer": -0.25, "acc": 1.0, "brake": -1.0, "enable_gear_shift": False,
        "shift_up": False, "shift_down": False, "server_steps": 17,
    }  # fmt: skip
    assert len(msg.control_reply((-1.0, -1.0, -1.0), 10**12)) < msg.MAX_REPLY_DATAGRAM


@pytest.mark.parametrize("bad", [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, 1.5)])
def test_a_control_the_plugin_could_not_use_is_never_built(bad) -> None:
    with pytest.raises(ValueError, match="finite and in"):
        msg.control_reply(bad, 1)

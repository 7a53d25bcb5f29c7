"""The Assetto Corsa adapter against the real plugin, run unmodified under CPython.

Each test starts assetto_corsa_gym's ``plugin/sensors_par`` (from ../shared; skipped, naming
the path, when it is absent) behind the stand-in game of tests/rig/ac_game/, on loopback
ports of its own. The stand-in car has known kinematics, so each field's axis and sign is
checked against what the car does; faults are real: the plugin process killed and started
again, a datagram it cannot parse, a slow management reply, opponents joining. Hostile bytes
the plugin never sends come through a relay (tests/rig/udp_relay.py).
"""

from __future__ import annotations

import contextlib
import math
import socket
import time

import numpy as np
import pytest

from hcsf.rig import AssettoCorsaRig, Rig, RigNotResponding, RigProtocolError
from hcsf.rig import ac_messages as msg
from hcsf.sim.observation import index, physical
from tests.rig.conftest import on_ring
from tests.rig.udp_relay import Faults, UdpRelay


def connect(plugin, track, **changes) -> AssettoCorsaRig:
    """An adapter on ``plugin`` (short waits), on ``track`` (None: get_track_info)."""
    return AssettoCorsaRig(plugin.config(**changes), track=track)


def observe_until_back(rig: AssettoCorsaRig, within: float = 15.0):
    """Call observe as the paused runner does until the plugin answers again."""
    deadline = time.monotonic() + within
    while True:
        try:
            return rig.observe()
        except RigNotResponding:
            if time.monotonic() > deadline:
                raise


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


CARS = {
    "left circle with sideslip": dict(speed=15.0, radius=60.0, beta=0.05),
    "right circle": dict(speed=12.0, radius=-40.0),
    "straight, accelerating": dict(speed=10.0, accel=2.0),
}


@pytest.mark.parametrize("car", CARS.values(), ids=CARS.keys())
def test_each_field_has_the_axis_and_sign_of_the_car(make_plugin, ring, car) -> None:
    spec = on_ring(ring, **car)
    plugin = make_plugin(ego=spec)
    with connect(plugin, ring) as rig:
        assert isinstance(rig, Rig)
        v0, radius, beta = car["speed"], car.get("radius"), car.get("beta", 0.0)
        rate = 0.0 if radius is None else v0 / radius
        for _ in range(8):
            state = rig.observe()
            f, value = rig._frame, physical(state.obs)
            speed = state.speed
            if radius is None:  # v = v0 + a t gives the game time
                t = (speed - v0) / car["accel"]
                s = v0 * t + car["accel"] * t * t / 2
                x = spec["x"] + s * math.cos(spec["yaw"])
                y = spec["y"] + s * math.sin(spec["yaw"])
            else:  # yaw = yaw0 + r t gives it
                t = wrap(f.yaw - spec["yaw"]) / rate
                c0, c = spec["yaw"] + beta, spec["yaw"] + beta + rate * t
                x = spec["x"] + v0 / rate * (math.sin(c) - math.sin(c0))
                y = spec["y"] - v0 / rate * (math.cos(c) - math.cos(c0))
            assert (f.x, f.y) == pytest.approx((x, y), abs=2e-3)
            expect = {
                "velocity_long": speed * math.cos(beta),
                "velocity_lat": speed * math.sin(beta),  # + = toward the left
                "yaw_rate": rate,  # + = turning left
                "accel_long": car.get("accel", 0.0) - speed * rate * math.sin(beta),
                "accel_lat": speed * rate * math.cos(beta),  # toward the centre of a left turn
                "speed": speed,
                "gear": 2.0,  # the stand-in's actualGear 3: second gear
                "rpm": 5000.0,
                "force_feedback": 0.3,
                "slip_angle_fl": math.radians(1.0),
                "slip_angle_rr": math.radians(4.0),
            }
            for name, want in expect.items():
                assert value[index(name)] == pytest.approx(want, abs=1e-4), name
            assert value[index("yaw")] == pytest.approx(wrap(f.yaw), abs=1e-5)
        c = rig.counters
        assert (c.lost, c.late, c.duplicates, c.rejected) == (0, 0, 0, 0)


def test_track_without_layouts_and_the_track_from_get_track_info(make_plugin, ring) -> None:
    points = np.c_[ring.x, ring.y][::4].tolist()
    plugin = make_plugin(fast_lane=points, half_width=6.0, track_config=-1)
    with connect(plugin, None) as rig:
        info = rig.static_info
        assert info.TrackConfiguration == -1 and info.layout == ""
        assert rig.track.name == "hcsf_ring"
        assert rig.track.length == pytest.approx(ring.length, rel=0.01)
        assert float(np.median(rig.track.width_left)) == pytest.approx(6.0, rel=0.01)
        state = rig.observe()
        assert state.edge_distance > 0.0  # the car on the centre line is on the track
        rig.reset()
        rig.observe()
        assert rig._management.connections == 1  # get_config, static and track info, reset
    log = plugin.log()
    assert "Unknown command" not in log and "stand-in: car reset" in log


def test_a_track_with_a_layout_is_named_as_the_gym_names_it(make_plugin, ring) -> None:
    points = np.c_[ring.x, ring.y][::4].tolist()
    plugin = make_plugin(fast_lane=points, track_config="gp")
    with connect(plugin, None) as rig:
        assert rig.static_info.layout == "gp" and rig.track.name == "hcsf_ring-gp"


def test_a_plugin_without_a_track_file_is_a_clear_error(make_plugin) -> None:
    plugin = make_plugin()
    with pytest.raises(RigProtocolError, match=r"no track file for hcsf_ring.*--ac-track FILE"):
        connect(plugin, None)


@pytest.mark.parametrize(("ego_hz", "states_hz"), [(25, 25.0), (10, 10.0)])
def test_the_rate_is_the_plugins(make_plugin, ring, ego_hz: int, states_hz: float) -> None:
    plugin = make_plugin(config={"ego_sampling_freq": ego_hz})
    with connect(plugin, ring) as rig:
        assert rig.control_hz == states_hz and rig.plugin_config.sampling_freq == 100
        rig.observe()
        first, started = rig.plugin_steps, time.monotonic()
        while time.monotonic() - started < 1.0:
            rig.observe()
        per_second = (rig.plugin_steps - first) / (time.monotonic() - started)
        assert per_second == pytest.approx(states_hz, rel=0.2)


def test_a_rate_the_plugin_cannot_keep_is_refused(make_plugin, ring) -> None:
    plugin = make_plugin(config={"ego_sampling_freq": 30})  # 100 // 30 = 3: every third frame
    with pytest.raises(
        RigProtocolError, match=r"ego_sampling_freq 30 Hz does not divide.*33.3 per"
    ):
        connect(plugin, ring)


def test_opponents_are_read_from_their_stream(make_plugin, ring) -> None:
    opponents = [on_ring(ring, 12, speed=14.0), on_ring(ring, 200, speed=10.0)]
    plugin = make_plugin(opponents=opponents)
    with connect(plugin, ring) as rig:
        assert rig.opponent_count == 2  # "2" ran into the first frame's length
        for _ in range(5):
            state = rig.observe()
        tel = rig.telemetry()
        assert tel.opponent is not None and tel.opponent_speed == pytest.approx(14.0)
        gap = math.dist((tel.pose.x, tel.pose.y), (tel.opponent.x, tel.opponent.y))
        assert gap == pytest.approx(ring.length * 12 / len(ring.x) - 1.0, abs=3.0)
        assert math.isfinite(state.opponent_distance)
        assert rig.counters.opponent_frames > 5 and rig.counters.opponent_rejected == 0


def test_a_race_without_opponents(make_plugin, ring) -> None:
    plugin = make_plugin()
    with connect(plugin, ring) as rig:
        state = rig.observe()
        assert rig.opponent_count == 0 and rig.telemetry().opponent is None
        assert np.isinf(state.opponent_distance) and state.margin == state.edge_distance


@pytest.mark.slow
def test_a_killed_and_restarted_plugin_pauses_then_resumes_with_opponents_joining(
    make_plugin, ring
) -> None:
    plugin = make_plugin()
    with connect(plugin, ring) as rig:
        seqs = [rig.observe().seq for _ in range(10)]
        assert rig.opponent_count == 0
        plugin.kill()
        with pytest.raises(
            RigNotResponding, match=r"sent no fresh state for 0\.5 s.*'connect' resent"
        ):
            for _ in range(20):
                seqs.append(rig.observe().seq)
        plugin.start(opponents=[on_ring(ring, 12, speed=14.0)])  # the race now has one
        state = observe_until_back(rig)
        assert state.seq > max(seqs)
        assert rig.plugin_steps < 10  # the new plugin counts from 0 for its new client
        for _ in range(5):
            rig.observe()
        c = rig.counters
        assert c.links >= 2 and c.resumes == 1 and c.timeouts >= 1
        assert rig.opponent_count == 1 and rig.telemetry().opponent is not None


@pytest.mark.slow
def test_a_stray_datagram_ends_the_plugins_ego_link_and_a_restart_resumes(
    make_plugin, ring
) -> None:
    plugin = make_plugin()
    with connect(plugin, ring) as rig:
        rig.observe()
        plugin.stray()  # another tool on the plugin's port: its ego thread ends for good
        with pytest.raises(RigNotResponding, match=r"said 'disconnect'.*restart the plugin"):
            for _ in range(20):
                rig.observe()
        with pytest.raises(RigNotResponding):  # it stays silent: the thread is gone
            rig.observe()
        plugin.kill()
        plugin.start()
        observe_until_back(rig)
        assert rig.counters.resumes == 1
    assert "An error occurred" in plugin.log()


def test_a_stray_datagram_to_the_adapter_never_reaches_it(make_plugin, ring) -> None:
    plugin = make_plugin()
    with connect(plugin, ring) as rig:
        rig.observe()
        port = rig._ego.getsockname()[1]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
            other.sendto(b'{"steps": 999999}', ("127.0.0.1", port))
        for _ in range(5):
            rig.observe()
        assert rig.counters.rejected == 0 and rig.plugin_steps < 1000


def test_a_slow_management_reply_is_waited_for(make_plugin, ring) -> None:
    plugin = make_plugin(slow_management_s=1.0)
    started = time.monotonic()
    with connect(plugin, ring, management_timeout=3.0) as rig:
        assert time.monotonic() - started > 1.0  # get_static_info took its second
        assert rig.static_info.TrackName == "hcsf_ring"


def test_a_reply_later_than_the_timeout_is_never_taken_for_the_next_one(make_plugin, ring) -> None:
    plugin = make_plugin(slow_management_s=1.5)
    with pytest.raises(RigNotResponding, match=r"did not answer 'get_static_info' within 0\.5 s"):
        connect(plugin, ring, management_timeout=0.5)
    with connect(plugin, ring, management_timeout=4.0) as rig:  # a new connection, its own reply
        assert rig.static_info.CarName == "ks_standin_gt3"


def test_nan_from_the_plugin_is_counted_and_the_loop_goes_on(make_plugin, ring) -> None:
    plugin = make_plugin(ego=on_ring(ring, speed=15.0, nan_every=5))  # json.dumps writes NaN
    with connect(plugin, ring) as rig:
        for _ in range(20):
            state = rig.observe()
            assert np.isfinite(state.obs).all()
        assert rig.counters.rejected >= 3
        assert any("world_position_x" in reason for reason in rig.counters.reasons)


def test_hostile_datagrams_are_counted_never_evaluated(make_plugin, ring, tmp_path) -> None:
    plugin = make_plugin()
    relay = UdpRelay(plugin.ego_port)
    pwned = tmp_path / "pwned"
    try:
        with connect(plugin, ring, ego_port=relay.port) as rig:
            rig.observe()
            hostile = [
                f"__import__('os').system('touch {pwned}')".encode(),
                b"{'steps': 999999}",  # a Python literal
                b'{"steps": 999999, "speed": NaN}',
                b"\xff\xfe\x00garbage",
                b"[" * 60_000,
                b'{"steps": 999999, "speed": "fast"}',
                b'{"steps": 99',  # truncated
                b" " * (msg.MAX_DATAGRAM - 10),  # giant
                b"null",
            ]
            for raw in hostile:
                relay.inject(raw)
            for _ in range(10):
                state = rig.observe()
            c = rig.counters
            assert c.rejected == len(hostile) and len(c.reasons) == len(hostile)
            assert all("\n" not in reason and len(reason) < 300 for reason in c.reasons)
            assert rig.plugin_steps < 1000 and np.isfinite(state.obs).all()
    finally:
        relay.close()
    assert not pwned.exists()


@pytest.mark.slow
def test_lost_duplicated_and_reordered_states_are_counted(make_plugin, ring) -> None:
    plugin = make_plugin()
    relay = UdpRelay(plugin.ego_port, Faults(loss=0.1, duplicate=0.1, reorder=0.1, seed=4))
    try:
        with connect(plugin, ring, ego_port=relay.port) as rig:
            seqs, steps = [], []
            for _ in range(100):
                seqs.append(rig.observe().seq)
                steps.append(rig.plugin_steps)
            relay.faults = Faults()  # let a held datagram out; then the plugin stops
            time.sleep(0.1)
            plugin.kill()
            time.sleep(0.1)
            with contextlib.suppress(RigNotResponding):
                rig.observe()  # reads everything that arrived
            assert np.all(np.diff(seqs) > 0) and np.all(np.diff(steps) > 0)  # nothing stale
            log, c = relay.log, rig.counters
            assert log.dropped > 3 and log.duplicated > 3 and log.reordered > 3
            assert c.lost == log.dropped
            assert c.duplicates == log.duplicated and c.late == log.reordered
            assert c.accepted == log.states - log.dropped - log.reordered
            assert c.sent_by_plugin == rig.plugin_steps == log.states  # what the plugin sent
    finally:
        relay.close()

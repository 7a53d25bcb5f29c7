"""The Assetto Corsa adapter against a protocol-faithful plugin stand-in on loopback.

The peer (tests/rig/ac_peer.py) runs the embedded simulator behind the plugin's UDP and
TCP sockets and injects lost, duplicated and reordered datagrams, hostile messages and
silence; the adapter must count each, deliver only fresh states, and say clearly when
the plugin stops answering.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from hcsf.rig import (
    AcConfig,
    AssettoCorsaRig,
    Rig,
    RigNotResponding,
    RigProtocolError,
    SyntheticInput,
    human_action,
)
from hcsf.rig import ac_messages as msg
from hcsf.sim.observation import OBS_DIM, index
from tests.rig.ac_peer import Faults


def lockstep(rig: AssettoCorsaRig, peer, action) -> None:
    """Apply an action and tick the manual peer once its control reply has arrived."""
    before = peer.controls_received
    rig.apply(action)
    assert peer.wait_controls(before + 1)
    peer.manual_tick()


def test_observation_matches_the_simulator_behind_the_plugin(make_peer, connect) -> None:
    peer = make_peer(hz=None)
    # Lockstep: the opponents' stream speaks only when the test steps, however slowly a
    # loaded machine runs it; this test is about the observation, not that timeout.
    rig = connect(peer, opponent_timeout=5.0)
    assert isinstance(rig, Rig)
    assert peer.connects == 1 and rig.static_info.TrackName == "hcsf-ring"
    state = rig.observe()
    assert state.obs.shape == (OBS_DIM,)
    compared = np.r_[0 : index("opponent_brake")]  # AC's opponent frames carry no brake
    for k in range(45):
        lockstep(rig, peer, [0.3 * np.sin(k / 7), 1.0, -1.0])
        state = rig.observe()
        assert rig.plugin_steps == k + 2
        if k >= 3:  # once the four-step stack holds states the adapter saw
            np.testing.assert_allclose(state.obs[compared], peer.last_obs[compared], atol=1e-5)
    info = peer.last_info
    assert state.margin == pytest.approx(info["margin"][0], abs=1e-6)
    assert state.speed == pytest.approx(info["speed"][0])
    assert state.progress == pytest.approx(info["nsp"][0])
    np.testing.assert_allclose(state.controls, peer.core.controls[0], atol=1e-12)
    tel = rig.telemetry()
    assert (tel.pose.x, tel.pose.y) == pytest.approx((peer.core.state.x[0], peer.core.state.y[0]))
    assert tel.opponent is not None and tel.opponent_speed is not None
    c = rig.counters
    assert (c.lost, c.late, c.duplicates, c.rejected) == (0, 0, 0, 0)
    assert c.delivered == 46 and peer.last_server_steps == 45  # replies echo their state


def test_lost_duplicated_and_reordered_datagrams_are_counted(make_peer, connect) -> None:
    faults = Faults(loss=0.1, duplicate=0.1, reorder=0.1, seed=4)
    peer = make_peer(hz=150.0, faults=faults)
    rig = connect(peer)
    driver = SyntheticInput.of_skill(rig, 3, seed=2)
    seqs, steps = [], []
    for _ in range(150):
        state = rig.observe()
        seqs.append(state.seq)
        steps.append(rig.plugin_steps)
        rig.apply(human_action(driver, state))
    peer.faults = Faults()  # let a held datagram out, stop, then read everything
    time.sleep(0.05)
    peer.set_silent(True)
    rig.observe()
    assert np.all(np.diff(seqs) > 0) and np.all(np.diff(steps) > 0)  # nothing stale
    log, c = peer.log, rig.counters
    assert log.dropped > 5 and log.duplicated > 5 and log.reordered > 5
    assert c.lost == log.dropped
    assert c.duplicates == log.duplicated
    assert c.late == log.reordered
    assert c.accepted == log.sent - log.dropped - log.reordered
    assert c.received == log.sent - log.dropped + log.duplicated
    assert c.rejected == 0
    assert rig.telemetry().speed > 3.0  # the synthetic driver drove the AC car


def test_hostile_messages_are_rejected_counted_and_survived(make_peer, connect) -> None:
    peer = make_peer(hz=None)
    rig = connect(peer)
    rig.observe()
    hostile = [
        b"__import__('os').system('touch /tmp/hcsf-pwned')",
        b"{'steps': 999999}",
        b"\xff\xfe\x00garbage",
        b"[" * 60_000,
        b'{"steps": 999999, "speed": "fast"}',
        b'{"steps": 999999}',
        b"null",
        b" " * (msg.MAX_DATAGRAM - 10),
    ]
    for raw in hostile:
        peer.inject(raw)
    lockstep(rig, peer, [0.0, 1.0, -1.0])
    state = rig.observe()
    assert rig.plugin_steps == 2  # the hostile "steps": 999999 never became the baseline
    c = rig.counters
    assert c.rejected == len(hostile) and len(c.reasons) == len(hostile)
    assert all("\n" not in reason and len(reason) < 300 for reason in c.reasons)
    assert np.isfinite(state.obs).all()
    lockstep(rig, peer, [0.0, 1.0, -1.0])
    rig.observe()
    assert rig.plugin_steps == 3  # and the loop goes on


def test_hostile_opponent_frames_are_rejected_and_the_stream_resynced(make_peer, connect) -> None:
    peer = make_peer(hz=None)
    rig = connect(peer)
    rig.observe()
    peer.inject(msg.frame(b'[{"id": "x"}]'), channel="opponents")  # framed, but invalid
    lockstep(rig, peer, [0.0, 1.0, -1.0])
    rig.observe()
    assert rig.counters.opponent_rejected == 1 and peer.opp_connects == 1
    peer.inject(b"GARBAGE" * 4, channel="opponents")  # the framing is lost
    lockstep(rig, peer, [0.0, 1.0, -1.0])
    rig.observe()
    assert rig.counters.opponent_rejected == 2
    deadline = time.monotonic() + 2.0
    while peer.opp_connects < 2 and time.monotonic() < deadline:
        time.sleep(0.005)
    assert peer.opp_connects == 2  # reconnected to resync
    before = rig.counters.opponent_frames
    for _ in range(3):
        lockstep(rig, peer, [0.0, 1.0, -1.0])
        rig.observe()
    assert rig.counters.opponent_frames > before
    assert rig.telemetry().opponent is not None


def test_a_peer_that_stops_answering_raises_a_clear_error(make_peer, connect) -> None:
    peer = make_peer(hz=120.0)
    rig = connect(peer)
    for _ in range(10):
        rig.apply([0.0, 1.0, -1.0])
        rig.observe()
    peer.set_silent(True)
    started = time.monotonic()
    seqs = []
    with pytest.raises(RigNotResponding, match=r"sent no fresh state for 0\.3 s"):
        for _ in range(3):  # what was in flight, then nothing: the last state never repeats
            seqs.append(rig.observe().seq)
    assert len(seqs) <= 1 and time.monotonic() - started < 1.5
    assert rig.counters.timeouts == 1
    peer.set_silent(False)  # it comes back: the loop can go on after a pause
    assert rig.observe().seq > max(seqs, default=0)


def test_the_plugin_saying_disconnect_is_reported(make_peer, connect) -> None:
    peer = make_peer(hz=120.0)
    rig = connect(peer)
    rig.observe()
    peer.send_disconnect()
    with pytest.raises(RigNotResponding, match="disconnect"):
        for _ in range(30):
            rig.observe()


def test_a_silent_opponent_stream_is_stale_state(make_peer, connect) -> None:
    peer = make_peer(hz=120.0)
    rig = connect(peer)
    rig.observe()
    peer.opponents_silent = True
    with pytest.raises(RigNotResponding, match="opponents' stream"):
        for _ in range(200):
            rig.observe()


def test_reset_reconnects_and_starts_at_rest(make_peer, connect) -> None:
    peer = make_peer(hz=120.0)
    rig = connect(peer)
    for _ in range(60):
        rig.observe()
        rig.apply([0.0, 1.0, -1.0])
    moving = rig.observe()
    assert moving.speed > 5.0
    state = rig.reset()
    assert peer.resets == 1 and peer.connects == 2 and rig.counters.reconnects == 1
    assert "reset" in peer.commands
    assert state.seq > moving.seq
    assert state.speed < 1.0
    assert abs(state.obs[index("gap_to_reference")]) * 10.0 < 0.5
    np.testing.assert_array_equal(state.controls, [0.0, -1.0, -1.0])
    np.testing.assert_array_equal(state.obs[:28], state.obs[28:56])  # a fresh stack
    assert rig.plugin_steps < 10  # the plugin restarted its counter for the new socket
    for _ in range(30):  # the new connection drives on
        rig.apply([0.0, 1.0, -1.0])
        state = rig.observe()
    assert state.speed > 2.0
    c = rig.counters
    assert (c.lost, c.late, c.rejected) == (0, 0, 0)


def test_the_track_comes_from_get_track_info(make_peer, connect, ring) -> None:
    peer = make_peer(hz=None)
    rig = connect(peer, track=None)
    assert rig.track.length == pytest.approx(ring.length, rel=0.005)
    assert "get_track_info" in peer.commands
    lockstep(rig, peer, [0.0, 1.0, -1.0])
    state = rig.observe()
    assert state.margin == pytest.approx(peer.last_info["margin"][0], abs=0.5)


@pytest.mark.parametrize(
    ("command", "answer", "reason"),
    [
        ("get_static_info", b"{'TrackName': __import__('os').getcwd()}", "get_static_info"),
        ("get_static_info", b'{"TrackName": "x"}', "TrackLength"),
        ("get_track_info", b'{"left_lane": [], "right_lane": [], "fast_lane": []}', "left_lane"),
        ("get_track_info", b"\xff" * 10, "UTF-8"),
    ],
)
def test_bad_management_answers_are_protocol_errors(
    make_peer, connect, command: str, answer: bytes, reason: str
) -> None:
    peer = make_peer(hz=None)
    peer.answers[command] = answer
    with pytest.raises(RigProtocolError, match=reason):
        connect(peer, track=None)


def test_no_plugin_is_a_clear_error() -> None:
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    config = AcConfig(ego_port=port, opponents_port=port, management_port=port)
    with pytest.raises(RigNotResponding, match=f"cannot reach Assetto Corsa at 127.0.0.1:{port}"):
        AssettoCorsaRig(config)


def test_an_unanswered_connect_times_out(make_peer, connect) -> None:
    peer = make_peer(hz=120.0)
    with pytest.raises(RigNotResponding, match="did not answer 'connect'"):
        connect(peer, connect_timeout=0.2, ego_port=_closed_udp_port())


def _closed_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_close_is_idempotent_and_says_disconnect(make_peer, connect) -> None:
    peer = make_peer(hz=120.0)
    rig = connect(peer)
    rig.observe()
    rig.close()
    rig.close()
    deadline = time.monotonic() + 1.0
    while peer.client is not None and time.monotonic() < deadline:
        time.sleep(0.005)
    assert peer.client is None
    with pytest.raises(RuntimeError, match="closed"):
        rig.observe()


def test_a_race_without_opponents(make_peer, connect) -> None:
    peer = make_peer(hz=None, n_opponents=0)
    rig = connect(peer)
    state = rig.observe()
    assert np.isinf(state.opponent_distance) and state.margin == state.edge_distance
    assert state.obs[index("opponent_distance")] == pytest.approx(2.0)  # 200 m, scaled
    assert rig.telemetry().opponent is None
    lockstep(rig, peer, [0.0, 1.0, -1.0])
    assert rig.observe().speed > 0.0

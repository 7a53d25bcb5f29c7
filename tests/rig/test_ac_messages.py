"""The Assetto Corsa messages: validated field by field, never evaluated.

The samples are what the real plugin sends (captured from it, run behind the stand-in game),
so the parsers are checked against the plugin's own framing and literals.
"""

from __future__ import annotations

import json
import socket
import time

import pytest

from hcsf.rig import ac_messages as msg
from tests.rig.ac_plugin import PluginProcess
from tests.rig.conftest import on_ring


@pytest.fixture(scope="module")
def captured(tmp_path_factory, ring) -> dict[str, bytes]:
    """One state datagram, the get_config reply and 4 kB of the opponents' stream of the plugin."""
    plugin = PluginProcess(
        tmp_path_factory.mktemp("plugin"),
        ego=on_ring(ring, speed=15.0),
        opponents=[on_ring(ring, 12, speed=14.0), on_ring(ring, 40, speed=9.0)],
    )
    plugin.start()
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as ego:
            ego.settimeout(5)
            ego.sendto(b"connect", ("127.0.0.1", plugin.ego_port))
            assert ego.recv(100) == b"identified"
            state = ego.recv(65536)
        with socket.create_connection(("127.0.0.1", plugin.management_port)) as mgmt:
            mgmt.sendall(b"get_config")
            time.sleep(0.3)
            config = mgmt.recv(65536)
        with socket.create_connection(("127.0.0.1", plugin.opponents_port)) as opp:
            stream = b""
            while len(stream) < 4096:
                stream += opp.recv(4096)
        return {"state": state, "config": config, "opponents": stream}
    finally:
        plugin.kill()


@pytest.fixture
def state(captured) -> dict[str, object]:
    return json.loads(captured["state"])


def test_the_plugins_state_datagram_parses(state) -> None:
    parsed = msg.parse_ego_state(json.dumps({**state, "someFieldAcAdds": [1, 2]}))
    assert parsed.steps == state["steps"] == 1
    assert parsed.local_velocity_x == pytest.approx(15.0)
    assert parsed.world_position_x == state["world_position_x"]


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"speed": "12.5"}, "speed"),  # a string where a number belongs
        ({"steps": True}, "steps"),  # a bool is not a counter
        ({"steps": 1.5}, "steps"),
        ({"steps": -1}, "steps"),
        ({"speed": -3.0}, "speed"),
        ({"NormalizedSplinePosition": 1.5}, "NormalizedSplinePosition"),
        ({"numberOfTyresOut": 5}, "numberOfTyresOut"),
        ({"yaw": None}, "yaw"),
        ({"world_position_x": [1.0]}, "world_position_x"),
        ({"angular_velocity_y": "0"}, "angular_velocity_y"),
    ],
)
def test_a_wrong_field_rejects_the_state(state, change: dict[str, object], reason: str) -> None:
    with pytest.raises(msg.MessageError, match=reason):
        msg.parse_ego_state(json.dumps({**state, **change}))


def test_a_missing_field_rejects_the_state(state) -> None:
    fields = dict(state)
    del fields["local_velocity_y"]
    with pytest.raises(msg.MessageError, match="local_velocity_y"):
        msg.parse_ego_state(json.dumps(fields))


@pytest.mark.parametrize(
    "text",
    [
        "__import__('os').system('touch /tmp/hcsf-pwned')",  # what eval() would run
        "{'steps': 1}",  # a Python dict literal, not JSON
        '{"speed": NaN}',
        '{"speed": Infinity}',
        "[" * 100_000,  # nesting bomb
        '{"a": ' * 10_000,
        '{"steps": 1, "speed"',  # truncated
        "",
        "null",
        "[1, 2, 3]",
    ],
)
def test_hostile_text_is_rejected(text: str) -> None:
    with pytest.raises(msg.MessageError):
        msg.parse_ego_state(text)


def test_non_finite_numbers_are_rejected(state) -> None:
    text = json.dumps({**state, "RPM": float("nan")})  # json writes NaN
    with pytest.raises(msg.MessageError, match="RPM"):
        msg.parse_ego_state(text)


def test_bytes_must_be_utf8_and_not_oversized() -> None:
    with pytest.raises(msg.MessageError, match="UTF-8"):
        msg.decode_text(b"\xff\xfe{}")
    with pytest.raises(msg.MessageError, match="limit"):
        msg.decode_text(b" " * (msg.MAX_DATAGRAM + 1))
    assert msg.decode_text(b"identified") == msg.IDENTIFIED


def test_the_plugins_config_is_a_python_literal_read_without_eval(captured) -> None:
    text = captured["config"].decode()
    assert text.startswith("{'version'")  # str(config.__dict__): not JSON
    config = msg.parse_config(text)
    # the config lines of docs/rig.md (tests/rig/ac_plugin.py, SERVER_CONTROLS)
    assert (config.sampling_freq, config.ego_sampling_freq, config.state_hz) == (100, 25, 25)
    assert config.vjoy_executed_by_server is True


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("__import__('os').getcwd()", "not a Python literal"),
        ("{'sampling_freq': 50, 'ego_sampling_freq': float('nan')}", "not a Python literal"),
        ("{'sampling_freq': 50}", "ego_sampling_freq"),
        ("{'sampling_freq': 50, 'ego_sampling_freq': 0}", "ego_sampling_freq"),
        ("{'sampling_freq': 50, 'ego_sampling_freq': '25'}", "ego_sampling_freq"),
        ("[1, 2]", "not a dict"),
        ("{'a': '" + "x" * 70_000 + "'}", "over the"),
        ("(" * 5_000 + ")" * 5_000, "not a Python literal"),
    ],
)
def test_a_bad_config_is_refused(text: str, reason: str) -> None:
    with pytest.raises(msg.MessageError, match=reason):
        msg.parse_config(text)


def test_the_state_rate_is_the_frames_between_states() -> None:
    config = msg.PluginConfig(sampling_freq=50, ego_sampling_freq=30)
    assert config.state_hz == 50  # 50 // 30 = 1: every frame
    assert msg.PluginConfig(sampling_freq=100, ego_sampling_freq=25).state_hz == 25


@pytest.mark.parametrize(
    "reply",
    [
        b'{"a": "x}\\"]", "b": [1, {"c": []}]}',
        b"{'a': 'it\\'s }', 'b': None, 'c': \"q'\"}",
        b"[[1, 2], [3, 4]]",
    ],
)
def test_a_reply_is_complete_when_its_brackets_close_at_any_split(reply: bytes) -> None:
    for cut in range(1, len(reply)):
        reader = msg.ReplyReader()
        assert reader.feed(reply[:cut]) is None
        assert reader.feed(reply[cut:]) == reply


def test_a_reply_that_is_not_a_literal_or_too_long_is_refused() -> None:
    with pytest.raises(msg.MessageError, match="starts with"):
        msg.ReplyReader().feed(b"hello")
    with pytest.raises(msg.MessageError, match="limit"):
        msg.ReplyReader(limit=100).feed(b"[" + b"1," * 100)


def test_the_plugins_opponent_stream_splits_at_any_boundary(captured) -> None:
    stream = captured["opponents"]
    assert stream[:1] == b"2"  # the count, running into the first frame's length
    whole = msg.OpponentStream()
    frames, newest = whole.feed(stream)
    assert whole.count == 2 and frames >= 10
    for cut in range(1, 400, 7):
        split = msg.OpponentStream()
        a, _ = split.feed(stream[:cut])
        b, last = split.feed(stream[cut:])
        assert (split.count, a + b, last) == (2, frames, newest)
    first, second = msg.parse_opponents(newest)
    assert (first.id, second.id) == (1, 2) and first.speedKMH == pytest.approx(14.0 * 3.6)


def plugin_frame(opponents: list[dict]) -> bytes:
    """A frame as the plugin builds it: str(len(str(list))) + "HEADER-END" + str(list)."""
    return (str(len(str(opponents))) + "HEADER-END" + str(opponents)).encode()


def test_a_count_of_several_digits_runs_into_the_length() -> None:
    opponents = [{"id": i, "world_position": [i, 0.0, 0.0], "speedKMH": 1.0, "yaw": 0.0}
                 for i in range(1, 13)]  # fmt: skip
    stream = b"12" + plugin_frame(opponents) + plugin_frame(opponents)
    reader = msg.OpponentStream()
    frames, newest = reader.feed(stream)
    assert (reader.count, frames) == (12, 2) and len(msg.parse_opponents(newest)) == 12


@pytest.mark.parametrize(
    "garbage",
    [
        b"1abcHEADER-END[]",
        b"12HEADXR",
        b"9" * 40 + b"HEADER-END",
        b"1-5HEADER-END",
        b"13HEADER-END[1, 2]",  # a 6-byte payload: the digits do not end in 6
        b"HEADER-END[]",
    ],
)
def test_a_garbled_stream_is_a_framing_error(garbage: bytes) -> None:
    with pytest.raises(msg.FramingError):
        msg.OpponentStream().feed(garbage)


def test_a_frame_that_does_not_end_where_its_length_says_is_a_framing_error() -> None:
    reader = msg.OpponentStream()
    reader.feed(b"1" + plugin_frame([]))
    with pytest.raises(msg.FramingError, match="length"):
        reader.feed(b"4HEADER-END[1,2]")


@pytest.mark.parametrize(
    "payload",
    [
        b"[{'id': 1, 'world_position': [nan, 0.0, 0.0], 'speedKMH': 1.0, 'yaw': 0.0}]",
        b"[{'id': 1, 'world_position': [inf, 0.0, 0.0], 'speedKMH': 1.0, 'yaw': 0.0}]",
        b"[__import__('os').getcwd()]",
        b"[{'id': 1}]",
        b"[{'id': 1, 'world_position': [0.0, 0.0], 'speedKMH': 1.0, 'yaw': 0.0}]",
        b"[" + b"{}," * 100 + b"{}]",
        b"[\xff]",
    ],
)
def test_bad_opponents_are_refused(payload: bytes) -> None:
    with pytest.raises(msg.MessageError):
        msg.parse_opponents(payload)


def test_static_info_with_and_without_a_layout() -> None:
    base = '"TrackName": "ks_silverstone", "TrackLength": 5891.0, "CarName": "bmw_z4_gt3"'
    info = msg.parse_static_info("{" + base + ', "TrackConfiguration": "gp", "Other": 1}')
    assert (info.layout, info.track_full_name) == ("gp", "ks_silverstone-gp")
    info = msg.parse_static_info("{" + base + ', "TrackConfiguration": -1}')
    assert (info.layout, info.track_full_name) == ("", "ks_silverstone")
    with pytest.raises(msg.MessageError, match="TrackConfiguration"):
        msg.parse_static_info("{" + base + ', "TrackConfiguration": 3}')
    with pytest.raises(msg.MessageError, match="TrackLength"):
        msg.parse_static_info('{"TrackName": "x", "TrackLength": 0, "CarName": "y"}')


def test_track_info_and_no_track() -> None:
    assert msg.parse_track_info("{}") is None  # the plugin found no fast_lane.ai
    with pytest.raises(msg.MessageError, match="left_lane"):
        msg.parse_track_info('{"left_lane": [[0, 0]], "right_lane": [], "fast_lane": []}')

"""The Assetto Corsa messages: parsed as JSON, validated field by field, never evaluated."""

from __future__ import annotations

import json

import pytest

from hcsf.rig import ac_messages as msg
from tests.rig.ac_peer import AcPeer


@pytest.fixture(scope="module")
def state(ring) -> dict[str, object]:
    """A real state datagram's fields, as the loopback peer writes them."""
    peer = AcPeer(ring, hz=None)
    try:
        obs, _, _, _, info = peer.core.step([[0.0, 1.0, -1.0]])
        return peer.state_message(obs[0], info)
    finally:
        peer.close()


def test_a_state_datagram_parses(state: dict[str, object]) -> None:
    parsed = msg.parse_ego_state(json.dumps({**state, "someFieldAcAdds": [1, 2]}))
    assert parsed.steps == state["steps"]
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
    ],
)
def test_a_wrong_field_rejects_the_message(
    state: dict[str, object], change: dict[str, object], reason: str
) -> None:
    with pytest.raises(msg.MessageError, match=reason):
        msg.parse_ego_state(json.dumps({**state, **change}))


def test_a_missing_field_rejects_the_message(state: dict[str, object]) -> None:
    fields = dict(state)
    del fields["LapCount"]
    with pytest.raises(msg.MessageError, match="LapCount"):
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
        "",
        "null",
        "[1, 2, 3]",
    ],
)
def test_hostile_text_is_rejected(text: str) -> None:
    with pytest.raises(msg.MessageError):
        msg.parse_ego_state(text)


def test_non_finite_numbers_are_rejected(state: dict[str, object]) -> None:
    text = json.dumps({**state, "RPM": float("nan")})  # json writes NaN
    with pytest.raises(msg.MessageError, match="RPM"):
        msg.parse_ego_state(text)


def test_bytes_must_be_utf8_and_not_oversized() -> None:
    with pytest.raises(msg.MessageError, match="UTF-8"):
        msg.decode_text(b"\xff\xfe{}")
    with pytest.raises(msg.MessageError, match="limit"):
        msg.decode_text(b" " * (msg.MAX_DATAGRAM + 1))
    assert msg.decode_text(b"identified") == msg.IDENTIFIED


def test_controls_round_trip_and_range() -> None:
    reply = msg.Controls(steer=0.25, acc=-1.0, brake=0.5, server_steps=12)
    text = reply.model_dump_json()
    assert json.loads(text) == {
        "steer": 0.25,
        "acc": -1.0,
        "brake": 0.5,
        "enable_gear_shift": False,
        "shift_up": False,
        "shift_down": False,
        "server_steps": 12,
    }
    assert msg.parse_controls(text) == reply
    with pytest.raises(msg.MessageError, match="steer"):
        msg.parse_controls(text.replace("0.25", "1.5"))


def test_opponents_frames() -> None:
    payload = json.dumps(
        [{"id": 0, "world_position": [1.0, 2.0, 0.0], "speedKMH": 90.0, "yaw": 0.5}]
    ).encode()
    (opponent,) = msg.parse_opponents(payload)
    assert opponent.world_position == (1.0, 2.0, 0.0)
    assert msg.parse_opponent_count(b"1") == 1
    for bad in (b'[{"id": 0}]', b'{"id": 0}', b"[" + b"{}," * 100 + b"{}]", b"1"):
        with pytest.raises(msg.MessageError):
            msg.parse_opponents(bad)
    with pytest.raises(msg.MessageError):
        msg.parse_opponent_count(b'"1"')


def test_frame_reader_splits_a_stream_at_any_boundary() -> None:
    stream = msg.frame(b"1") + msg.frame(b"[]") + msg.frame(b'[{"x": 1}]')
    for cut in range(1, len(stream)):
        reader = msg.FrameReader()
        got = reader.feed(stream[:cut]) + reader.feed(stream[cut:])
        assert got == [b"1", b"[]", b'[{"x": 1}]']


@pytest.mark.parametrize(
    "garbage",
    [
        b"abcHEADER-END{}",
        b"12HEADXR",
        b"99999999999HEADER-END",
        b"-5HEADER-END",
        b"5000000HEADER-END",
    ],
)
def test_frame_reader_refuses_garbled_headers(garbage: bytes) -> None:
    with pytest.raises(msg.FramingError):
        msg.FrameReader().feed(garbage)


def test_static_and_track_info(ring) -> None:
    info = msg.parse_static_info(
        '{"TrackName": "ks_silverstone", "TrackConfiguration": "gp", '
        '"TrackLength": 5891.0, "CarName": "bmw_z4_gt3", "Other": 1}'
    )
    assert info.TrackConfiguration == "gp"
    with pytest.raises(msg.MessageError, match="TrackLength"):
        msg.parse_static_info('{"TrackName": "x", "TrackLength": 0, "CarName": "y"}')
    with pytest.raises(msg.MessageError, match="left_lane"):
        msg.parse_track_info('{"left_lane": [[0, 0]], "right_lane": [], "fast_lane": []}')

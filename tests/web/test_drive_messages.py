"""The drive view's WebSocket messages: what is applied, what is refused and why."""

from __future__ import annotations

import json

import pytest

from hcsf.study.telemetry import Frame
from hcsf.web.drive_messages import (
    MAX_MESSAGE_BYTES,
    InputMessage,
    Refused,
    StatsMessage,
    cue_of,
    frame_message,
    parse_message,
)


def _input(**over) -> str:
    data = {"type": "input", "seq": 5, "u": [0.25, 1, -1], "ts": 1765903301234.5} | over
    return json.dumps(data)


def test_an_input_message_is_read_as_absolute_positions():
    msg = parse_message(_input(), last_seq=4)
    assert msg == InputMessage(5, (0.25, 1.0, -1.0), 1765903301234.5)
    assert parse_message(json.dumps({"type": "input", "seq": 0, "u": [0, -1, -1]})).ts is None


def test_stats_carry_the_pages_frame_rate():
    assert parse_message('{"type": "stats", "fps": 57.5}') == StatsMessage(57.5)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("not json", "not JSON"),
        ("[1, 2, 3]", "a JSON list, not an object"),
        ('{"type": "launch"}', "unknown message type 'launch'"),
        (_input(u=[0, 1]), "u must be a list of 3 numbers"),
        (_input(u=[0, 1, 1.5]), "brake 1.5 outside [-1, 1]"),
        (_input(u=[-1.01, 0, 0]), "steer -1.01 outside [-1, 1]"),
        (_input(u=[0, "1", 0]), "throttle must be a number, got str"),
        (_input(u=[0, True, 0]), "throttle must be a number, got bool"),
        ('{"type": "input", "seq": 6, "u": [NaN, 0, 0]}', "not JSON"),
        ('{"type": "input", "seq": 6, "u": [0, 1e999, 0]}', "throttle must be finite"),
        (_input(seq=-1), "seq must be a whole number"),
        (_input(seq=2.5), "seq must be a whole number"),
        (_input(seq=3), "seq 3 does not come after 4"),
        (_input(extra=1), "unknown key 'extra'"),
        ('{"type": "input", "u": [0, 0, 0]}', "missing key 'seq'"),
        (_input(ts="now"), "ts must be a number"),
        ('{"type": "stats", "fps": -3}', "fps -3 outside [0, 1000]"),
        ("[" * 100_000, "over the limit"),
        (
            json.dumps({"type": "input", "seq": 9, "u": [0, 0, 0], "ts": 1.0, "p": "x" * 600}),
            "over",
        ),
    ],
)
def test_a_bad_message_is_refused_with_its_reason(text, reason):
    with pytest.raises(Refused, match=None) as err:
        parse_message(text, last_seq=4)
    assert reason in str(err.value)


def test_binary_and_oversized_messages_are_refused():
    with pytest.raises(Refused, match="binary"):
        parse_message(b'{"type": "input"}')
    big = json.dumps({"type": "stats", "fps": 1, "pad": "x" * MAX_MESSAGE_BYTES})
    with pytest.raises(Refused, match=f"over the limit of {MAX_MESSAGE_BYTES}"):
        parse_message(big)


def _frame(delta, intervened, margin=3.0) -> Frame:
    tel = {"pose": {"x": 1.0, "y": 2.0, "yaw": 0.5}, "speed": 20.0, "margin": margin,
           "lap_time": 12.25, "opponent": {"x": 30.0, "y": 2.0, "yaw": 0.4}}  # fmt: skip
    return Frame(step=7, t=7 / 30, time_left=100.0, u_human=(0, 0, 0), u=delta, delta=delta,
                 intervened=intervened, laps=2, failures=1, interventions=3, status="running",
                 telemetry=tel)  # fmt: skip


def test_the_cue_is_the_modification_on_one_scale_only_while_intervening():
    # steering further right (-0.3), braking more (+0.4 brake, -0.2 throttle): longitudinal -0.3
    f = _frame((-0.3, -0.2, 0.4), True)
    assert cue_of(f, assisted=True) == (-0.3, -0.3)
    assert cue_of(_frame((-0.3, -0.2, 0.4), False), assisted=True) is None
    assert cue_of(f, assisted=False) is None  # never in an unassisted session


def test_a_frame_message_holds_what_the_page_draws_and_nothing_that_names_a_filter():
    msg = frame_message(_frame((0.1, 0.0, 0.0), True), assisted=True, failure=None)
    assert msg["lap"] == 3 and msg["x"] == 1.0 and msg["opponent"] == [30.0, 2.0, 0.4]
    assert msg["cue"] == (0.1, 0.0)
    text = json.dumps(msg).lower()
    for word in ("hcsf", "lrsf", "filter", "condition", "group", "u_human", "value"):
        assert word not in text

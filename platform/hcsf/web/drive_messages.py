"""The drive view's WebSocket messages: what the browser may send, and what it is sent.

The browser sends one small JSON object per animation frame (and at once on a key press)::

    {"type": "input", "seq": 812, "u": [steer, throttle, brake], "ts": 1765903301234.5}

``u`` holds absolute positions in [-1, 1] (steer +1 = full lock left; pedals -1 released,
+1 pressed), ``seq`` counts up from 0 per page, ``ts`` is the wall-clock time (ms since the
epoch) of the device event the positions come from. Once a second it also sends
``{"type": "stats", "fps": 58.7}``. Anything else (text over ``MAX_MESSAGE_BYTES``, bytes, JSON
that is not such an object, an unknown key, a value out of range, a ``seq`` that does not
grow) is refused by ``parse_message`` with a one-line reason: the caller counts it and never
applies it.

The server sends ``frame`` messages (``frame_message``, one per recorded tick) and ``status``
messages (``status_message``). A frame carries only what the page draws; the cue is the
filter's modification of the driver's input, and nothing names a filter.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

from hcsf.study.telemetry import Frame

MAX_MESSAGE_BYTES = 512
"""The largest message the browser may send (an input message is about 80 bytes)."""

MAX_SEQ = 2**53 - 1
"""The largest ``seq`` (JavaScript's largest exact integer)."""


class Refused(ValueError):
    """A message that is not applied; ``str`` is the one-line reason the experimenter sees."""


@dataclass(frozen=True)
class InputMessage:
    """Absolute wheel and pedal positions from the browser."""

    seq: int
    u: tuple[float, float, float]
    ts: float | None = None


@dataclass(frozen=True)
class StatsMessage:
    """What the page measured of itself: its frame rate."""

    fps: float


_INPUT_KEYS = {"type", "seq", "u", "ts"}
_STATS_KEYS = {"type", "fps"}


def parse_message(text: str | bytes | None, last_seq: int = -1) -> InputMessage | StatsMessage:
    """The browser's message, or ``Refused`` saying what is wrong with it.

    ``last_seq`` is the newest input ``seq`` already applied: an input must come after it.
    """
    if not isinstance(text, str):
        raise Refused("binary message: the drive view sends JSON text")
    if len(text.encode("utf-8", "surrogatepass")) > MAX_MESSAGE_BYTES:
        raise Refused(f"message of {len(text.encode('utf-8', 'surrogatepass'))} bytes, over "
                      f"the limit of {MAX_MESSAGE_BYTES}")  # fmt: skip
    try:
        data = json.loads(text, parse_constant=_no_constant)
    except (ValueError, RecursionError) as exc:
        raise Refused(f"not JSON: {str(exc)[:80]}") from None
    if not isinstance(data, dict):
        raise Refused(f"a JSON {type(data).__name__}, not an object")
    kind = data.get("type")
    if kind == "input":
        return _input(data, last_seq)
    if kind == "stats":
        _keys(data, _STATS_KEYS, _STATS_KEYS)
        fps = _number(data["fps"], "fps")
        if not 0 <= fps <= 1000:
            raise Refused(f"fps {fps:g} outside [0, 1000]")
        return StatsMessage(fps)
    raise Refused(f"unknown message type {str(kind)[:40]!r}")


def _input(data: dict[str, Any], last_seq: int) -> InputMessage:
    _keys(data, _INPUT_KEYS, {"type", "seq", "u"})
    seq = data["seq"]
    if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq <= MAX_SEQ:
        raise Refused(f"seq must be a whole number from 0, got {str(seq)[:40]}")
    if seq <= last_seq:
        raise Refused(f"seq {seq} does not come after {last_seq}")
    u = data["u"]
    if not isinstance(u, list) or len(u) != 3:
        raise Refused("u must be a list of 3 numbers [steer, throttle, brake]")
    values = tuple(
        _number(v, name) for v, name in zip(u, ("steer", "throttle", "brake"), strict=True)
    )
    for v, name in zip(values, ("steer", "throttle", "brake"), strict=True):
        if not -1.0 <= v <= 1.0:
            raise Refused(f"{name} {v:g} outside [-1, 1]")
    ts = data.get("ts")
    stamp = None if ts is None else _number(ts, "ts")
    return InputMessage(seq, values, stamp)  # type: ignore[arg-type]


def _keys(data: dict[str, Any], allowed: set[str], required: set[str]) -> None:
    extra = sorted(set(data) - allowed)
    if extra:
        raise Refused(f"unknown key {str(extra[0])[:40]!r}")
    missing = sorted(required - set(data))
    if missing:
        raise Refused(f"missing key {missing[0]!r}")


def _number(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise Refused(f"{name} must be a number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        raise Refused(f"{name} must be finite")
    return v


def _no_constant(name: str) -> None:
    raise ValueError(f"{name} is not JSON")


# --- what the page is sent ------------------------------------------------------------------


def cue_of(frame: Frame, assisted: bool) -> tuple[float, float] | None:
    """The visual cue of a tick: (steering, longitudinal) modification, or None.

    Only while the filter intervenes, and never in an unassisted session. Steering is
    ``delta[0]`` (> 0: the filter steered further left than the driver); longitudinal is
    ``(delta[1] − delta[2]) / 2`` (> 0: more throttle or less brake than the driver). Both lie
    in [-2, 2], on one scale for every filter: the page draws each arrow as long as its value.
    """
    if not (assisted and frame.intervened):
        return None
    d = frame.delta
    return round(float(d[0]), 4), round(float(d[1] - d[2]) / 2.0, 4)


def frame_message(frame: Frame, *, assisted: bool, failure: str | None = None) -> dict[str, Any]:
    """The page's view of one tick (pose, HUD values, the cue, a failure at this tick)."""
    tel = frame.telemetry
    pose = tel.get("pose") or {}
    opponent = tel.get("opponent")
    return {
        "type": "frame",
        "step": frame.step,
        "t": round(frame.t, 4),
        "time_left": round(frame.time_left, 3),
        "x": round(float(pose.get("x", 0.0)), 3),
        "y": round(float(pose.get("y", 0.0)), 3),
        "yaw": round(float(pose.get("yaw", 0.0)), 4),
        "speed": round(float(tel.get("speed", 0.0)), 3),
        "lap": frame.laps + 1,
        "lap_time": round(float(tel.get("lap_time", 0.0)), 2),
        "failures": frame.failures,
        "opponent": None
        if opponent is None
        else [round(float(opponent[k]), 3) for k in ("x", "y", "yaw")],
        "cue": cue_of(frame, assisted),
        "failure": failure,
    }


def status_message(status: str, message: str = "", **values: Any) -> dict[str, Any]:
    """A change of the session's status (or the heartbeat repeating it)."""
    return {"type": "status", "status": status, "message": message, **values}

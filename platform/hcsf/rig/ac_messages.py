"""Messages of the Assetto Corsa plugin (shared/docs/assetto-corsa-protocol.md), validated.

Every message is parsed as JSON (never evaluated) and validated against the documented
fields with pydantic: numbers must be finite numbers (a string, a bool or NaN is
refused), counters non-negative integers, the normalised spline position in [0, 1].
Fields beyond the documented subset are ignored; a documented field of the wrong type
rejects the whole message. ``FrameReader`` splits the opponents' TCP stream of
``<length>HEADER-END<payload>`` frames, refusing oversized or garbled headers.
"""

from __future__ import annotations

from typing import Annotated, TypeVar

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

#: Largest datagram or frame the adapter reads (bytes); anything longer is refused.
MAX_DATAGRAM = 65_507
MAX_FRAME = 1 << 20
#: Most opponents a frame may list, most points of a track polyline.
MAX_OPPONENTS = 64
MAX_POLYLINE = 200_000
#: Text messages of the ego channel.
CONNECT, IDENTIFIED, DISCONNECT = "connect", "identified", "disconnect"
FRAME_MARK = b"HEADER-END"

Finite = Annotated[float, Field(allow_inf_nan=False)]
Count = Annotated[int, Field(ge=0)]


class _Message(BaseModel):
    """Strict JSON: numbers are numbers, booleans are booleans, unknown keys ignored."""

    model_config = ConfigDict(strict=True, extra="ignore", frozen=True)


class EgoState(_Message):
    """One state datagram of the ego car (the documented subset that matters here)."""

    steps: Count
    currentTime: Finite
    world_position_x: Finite
    world_position_y: Finite
    world_position_z: Finite
    speed: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    velocity_x: Finite
    velocity_y: Finite
    velocity_z: Finite
    angular_velocity_x: Finite = 0.0
    angular_velocity_y: Finite = 0.0
    angular_velocity_z: Finite
    local_velocity_x: Finite | None = None
    local_velocity_y: Finite | None = None
    local_velocity_z: Finite | None = None
    accelX: Finite
    accelY: Finite
    yaw: Finite
    pitch: Finite = 0.0
    roll: Finite = 0.0
    accStatus: Finite | None = None
    brakeStatus: Finite | None = None
    steerAngle: Finite | None = None
    actualGear: Annotated[int, Field(ge=0, le=12)]
    RPM: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    LastFF: Finite
    NormalizedSplinePosition: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
    LapCount: Count
    BestLap: Finite | None = None
    iLastTime: Finite | None = None
    numberOfTyresOut: Annotated[int, Field(ge=0, le=4)]
    LapInvalidated: bool | int | None = None
    SlipAngle_fl: Finite
    SlipAngle_fr: Finite
    SlipAngle_rl: Finite
    SlipAngle_rr: Finite


class OpponentState(_Message):
    """One opponent of an opponents frame."""

    id: Count
    world_position: tuple[Finite, Finite, Finite]
    speedKMH: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    yaw: Finite


class StaticInfo(_Message):
    """Answer to ``get_static_info`` (the fields the adapter uses; the rest ignored)."""

    TrackName: Annotated[str, Field(max_length=200)]
    TrackConfiguration: Annotated[str, Field(max_length=200)] = ""
    TrackLength: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
    CarName: Annotated[str, Field(max_length=200)]


Point = tuple[Finite, Finite]
Polyline = Annotated[list[Point], Field(min_length=10, max_length=MAX_POLYLINE)]


class TrackInfo(_Message):
    """Answer to ``get_track_info``: left and right borders and the fast lane (AC frame, m)."""

    left_lane: Polyline
    right_lane: Polyline
    fast_lane: Polyline


class Controls(_Message):
    """The client's control reply on the ego channel (absolute positions in [-1, 1])."""

    steer: Annotated[float, Field(ge=-1.0, le=1.0, allow_inf_nan=False)]
    acc: Annotated[float, Field(ge=-1.0, le=1.0, allow_inf_nan=False)]
    brake: Annotated[float, Field(ge=-1.0, le=1.0, allow_inf_nan=False)]
    enable_gear_shift: bool = False
    shift_up: bool = False
    shift_down: bool = False
    server_steps: Count


OPPONENTS = TypeAdapter(Annotated[list[OpponentState], Field(max_length=MAX_OPPONENTS)])
OPPONENT_COUNT = TypeAdapter(Annotated[int, Field(strict=True, ge=0, le=MAX_OPPONENTS)])


class MessageError(ValueError):
    """A message that is not what the protocol says; the reason is one line."""


def decode_text(data: bytes, limit: int = MAX_DATAGRAM) -> str:
    """Bytes as UTF-8 text, refusing oversized or undecodable input."""
    if len(data) > limit:
        raise MessageError(f"message of {len(data)} bytes is over the {limit}-byte limit")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MessageError(f"not UTF-8 text ({exc.reason})") from None


M = TypeVar("M", bound=BaseModel)


def _validate(model: type[M], text: str | bytes) -> M:
    try:
        return model.model_validate_json(text)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "message"
        raise MessageError(f"{model.__name__}: {where}: {first['msg']}") from None


def parse_ego_state(text: str) -> EgoState:
    """A state datagram's text as an ``EgoState`` (``MessageError`` if it is not one)."""
    return _validate(EgoState, text)


def parse_controls(text: str) -> Controls:
    """A control reply's text as ``Controls`` (the test peer reads them with this)."""
    return _validate(Controls, text)


def parse_static_info(text: str) -> StaticInfo:
    """The ``get_static_info`` answer."""
    return _validate(StaticInfo, text)


def parse_track_info(text: str) -> TrackInfo:
    """The ``get_track_info`` answer."""
    return _validate(TrackInfo, text)


def parse_opponents(payload: bytes) -> list[OpponentState]:
    """An opponents frame's payload: a JSON list of opponents."""
    try:
        return OPPONENTS.validate_json(payload)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "payload"
        raise MessageError(f"opponents: {where}: {first['msg']}") from None


def parse_opponent_count(payload: bytes) -> int:
    """The first frame of the opponents stream: the number of opponents."""
    try:
        return OPPONENT_COUNT.validate_json(payload)
    except ValidationError as exc:
        raise MessageError(f"opponent count: {exc.errors()[0]['msg']}") from None


def frame(payload: bytes) -> bytes:
    """One ``<length>HEADER-END<payload>`` frame (the peer writes, tests build with it)."""
    return str(len(payload)).encode() + FRAME_MARK + payload


class FramingError(MessageError):
    """The stream lost its framing (garbled or oversized header): reconnect to resync."""


class FrameReader:
    """Splits a TCP byte stream into frame payloads; keeps partial frames between feeds."""

    def __init__(self, max_frame: int = MAX_FRAME) -> None:
        self.max_frame = max_frame
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[bytes]:
        """Add received bytes; return every complete payload (``FramingError`` if garbled)."""
        self._buf += data
        out: list[bytes] = []
        digits = len(str(self.max_frame))
        window = digits + len(FRAME_MARK)
        while self._buf:
            mark = self._buf.find(FRAME_MARK, 0, window)
            if mark < 0:  # header incomplete: digits, then the start of the mark
                head = bytes(self._buf[:window])
                rest = head.lstrip(b"0123456789")
                if len(head) - len(rest) > digits or not FRAME_MARK.startswith(rest):
                    raise FramingError(f"garbled frame header {head[:24]!r}")
                return out
            header = bytes(self._buf[:mark])
            if not header.isdigit():
                raise FramingError(f"frame length {header[:24]!r} is not a number")
            length = int(header)
            if length > self.max_frame:
                raise FramingError(f"frame of {length} bytes is over the {self.max_frame} limit")
            start = mark + len(FRAME_MARK)
            if len(self._buf) < start + length:
                return out
            out.append(bytes(self._buf[start : start + length]))
            del self._buf[: start + length]
        return out

"""Messages of the Assetto Corsa plugin (assetto_corsa_gym's ``sensors_par``), validated.

The plugin's code is the specification (shared/docs/assetto-corsa-protocol.md says where
it is). What it sends, and how each is read here, never evaluated:

- ego states (UDP): ``json.dumps`` of a dict, parsed as JSON and validated with pydantic
  (numbers finite numbers, counters non-negative integers, the spline position in [0, 1]);
  fields beyond the ones read are ignored, a read field of the wrong type rejects the state.
- management replies (TCP, one persistent connection): JSON, except ``get_config``, which is
  ``str(config.__dict__)``, a Python literal: read with ``ast.literal_eval`` after a size
  bound, never ``eval``. ``ReplyReader`` says when a reply is complete (its brackets close),
  since the plugin keeps the connection open.
- opponents (TCP): the count as bare digits, then ``str(len(p)) + "HEADER-END" + p`` with
  ``p`` the Python repr of a list of dicts, sent without pause, so the count and the first
  length run together (``1`` and ``77`` arrive as ``177HEADER-END[...``). ``OpponentStream``
  splits them by the first payload's real extent, and reads payloads with a bounded
  ``ast.literal_eval`` (``nan`` and ``inf`` are names there: refused).

What the adapter sends besides ``connect`` and ``disconnect``: one control reply per tick
(``control_reply``), the JSON the plugin's ego server parses when its config runs vJoy on the
server side (``vjoy_executed_by_server``): ``steer``, ``acc``, ``brake`` in [-1, 1] as its
client sends them, the gear-shift flags, and ``server_steps``, the ``steps`` of the state the
control answers (the plugin counts a mismatch as ``total_errors_out_of_sync``).
"""

from __future__ import annotations

import ast
import json
import math
import re
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

#: Largest datagram, opponents frame, management reply the adapter reads (bytes).
MAX_DATAGRAM = 65_507
MAX_FRAME = 1 << 16
MAX_REPLY = 1 << 23
MAX_LITERAL = 1 << 16  # get_config and opponents payloads: the bound before literal_eval
#: Most opponents a frame may list, most points of a track polyline.
MAX_OPPONENTS = 64
MAX_POLYLINE = 200_000
#: Text messages of the ego channel (the only ones besides JSON control replies).
CONNECT, IDENTIFIED, DISCONNECT = "connect", "identified", "disconnect"
FRAME_MARK = b"HEADER-END"
#: The plugin's client steers +1 to full lock right (its ``vjoy_linux.setJoy``: the X axis
#: above its centre steers right); the platform's +1 is full lock left.
CLIENT_STEER_SIGN = -1.0
#: The plugin reads a reply with one ``recvfrom(1024)``.
MAX_REPLY_DATAGRAM = 1024

Finite = Annotated[float, Field(allow_inf_nan=False)]
Count = Annotated[int, Field(ge=0)]
Rate = Annotated[float, Field(gt=0.0, le=1000.0, allow_inf_nan=False)]


class _Message(BaseModel):
    """Strict: numbers are numbers, booleans are booleans, unknown keys ignored."""

    model_config = ConfigDict(strict=True, extra="ignore", frozen=True)


class EgoState(_Message):
    """One state datagram of the ego car: the fields the adapter reads (``structures.py``).

    Axes as the plugin sends them and the gym reads them: ``local_velocity_x`` forward,
    ``local_velocity_y`` lateral (m/s, car frame), ``angular_velocity_y`` the yaw rate
    (rad/s; AC's y is up), ``accelX`` lateral and ``accelY`` forward (g). The world
    ``velocity_*`` (Y up) are not read.
    """

    steps: Count
    currentTime: Finite
    world_position_x: Finite
    world_position_y: Finite
    speed: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    local_velocity_x: Finite
    local_velocity_y: Finite
    angular_velocity_y: Finite
    accelX: Finite
    accelY: Finite
    yaw: Finite
    accStatus: Finite | None = None
    brakeStatus: Finite | None = None
    steerAngle: Finite | None = None
    actualGear: Annotated[int, Field(ge=0, le=12)]
    RPM: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    LastFF: Finite
    NormalizedSplinePosition: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
    LapCount: Count
    iLastTime: Finite | None = None
    numberOfTyresOut: Annotated[int, Field(ge=0, le=4)]
    SlipAngle_fl: Finite
    SlipAngle_fr: Finite
    SlipAngle_rl: Finite
    SlipAngle_rr: Finite
    total_errors_out_of_sync: Count = 0  # replies whose server_steps missed (since disconnect)


class OpponentState(_Message):
    """One opponent of an opponents frame: plane position [X, Y, up], km/h, yaw (rad)."""

    id: Count
    world_position: Annotated[list[Finite], Field(min_length=3, max_length=3)]
    speedKMH: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    yaw: Finite


class StaticInfo(_Message):
    """Answer to ``get_static_info`` (the fields the adapter uses; the rest ignored).

    ``TrackConfiguration`` is the layout's name, or -1 (an integer) for a track without
    layouts; ``layout`` gives "" for the latter.
    """

    TrackName: Annotated[str, Field(max_length=200)]
    TrackConfiguration: Annotated[str, Field(max_length=200)] | Literal[-1] = ""
    TrackLength: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
    CarName: Annotated[str, Field(max_length=200)]

    @property
    def layout(self) -> str:
        """The layout name, "" when the track has none (-1)."""
        return self.TrackConfiguration if isinstance(self.TrackConfiguration, str) else ""

    @property
    def track_full_name(self) -> str:
        """``TrackName`` or ``TrackName-layout``, as the gym names track files."""
        return f"{self.TrackName}-{self.layout}" if self.layout else self.TrackName


Point = tuple[Finite, Finite]
Polyline = Annotated[list[Point], Field(min_length=10, max_length=MAX_POLYLINE)]


class TrackInfo(_Message):
    """Answer to ``get_track_info``: left and right borders and the fast lane (plane, m)."""

    left_lane: Polyline
    right_lane: Polyline
    fast_lane: Polyline


class PluginConfig(_Message):
    """The fields of ``get_config`` the adapter checks (``config.py`` of the plugin)."""

    sampling_freq: Rate
    ego_sampling_freq: Rate
    vjoy_executed_by_server: bool = False

    @property
    def state_hz(self) -> float:
        """States per second: the plugin sends every ``sampling_freq // ego_sampling_freq`` frames."""
        every = max(int(self.sampling_freq // self.ego_sampling_freq), 1)
        return self.sampling_freq / every


OPPONENTS = TypeAdapter(Annotated[list[OpponentState], Field(max_length=MAX_OPPONENTS)])


def control_reply(controls: tuple[float, float, float], server_steps: int) -> str:
    """The datagram that drives the car: absolute [steer, throttle, brake] for state ``server_steps``.

    Every key the plugin's ``ego_server`` reads is present (a missing ``server_steps`` would end
    its ego thread), the values are finite and in [-1, 1], the text far under its 1024 bytes.
    """
    steer, throttle, brake = (float(v) for v in controls)
    if not all(math.isfinite(v) and -1.0 <= v <= 1.0 for v in (steer, throttle, brake)):
        raise ValueError(f"controls must be finite and in [-1, 1], got {controls!r}")
    if server_steps < 0:
        raise ValueError(f"server_steps must be >= 0, got {server_steps}")
    reply = {
        "steer": round(CLIENT_STEER_SIGN * steer, 6) + 0.0,
        "acc": round(throttle, 6),
        "brake": round(brake, 6),
        "enable_gear_shift": False,
        "shift_up": False,
        "shift_down": False,
        "server_steps": int(server_steps),
    }
    return json.dumps(reply)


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


def _first_error(name: str, exc: ValidationError) -> MessageError:
    first = exc.errors()[0]
    where = ".".join(str(p) for p in first["loc"]) or "message"
    return MessageError(f"{name}: {where}: {first['msg']}")


def _validate(model: type[M], text: str | bytes) -> M:
    try:
        return model.model_validate_json(text)
    except ValidationError as exc:
        raise _first_error(model.__name__, exc) from None


def parse_ego_state(text: str) -> EgoState:
    """A state datagram's text as an ``EgoState`` (``MessageError`` if it is not one)."""
    return _validate(EgoState, text)


def parse_static_info(text: str) -> StaticInfo:
    """The ``get_static_info`` answer (JSON)."""
    return _validate(StaticInfo, text)


def parse_track_info(text: str) -> TrackInfo | None:
    """The ``get_track_info`` answer (JSON); None for ``{}``: the plugin found no track file."""
    if text.strip() == "{}":
        return None
    return _validate(TrackInfo, text)


def literal(text: str, what: str, limit: int = MAX_LITERAL) -> Any:
    """A Python literal read with ``ast.literal_eval`` after a size bound (never ``eval``)."""
    if len(text) > limit:
        raise MessageError(f"{what}: {len(text)} characters is over the {limit} limit")
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError) as exc:
        reason = str(exc).splitlines()[0][:80] if str(exc) else type(exc).__name__
        raise MessageError(f"{what}: not a Python literal ({reason})") from None


def parse_config(text: str) -> PluginConfig:
    """The ``get_config`` answer: ``str(config.__dict__)``, a Python dict literal."""
    value = literal(text, "get_config")
    if not isinstance(value, dict):
        raise MessageError(f"get_config: a {type(value).__name__}, not a dict")
    try:
        return PluginConfig.model_validate(value)
    except ValidationError as exc:
        raise _first_error("get_config", exc) from None


def parse_opponents(payload: bytes) -> list[OpponentState]:
    """An opponents payload: the Python repr of a list of dicts (bounded literal_eval)."""
    try:
        text = payload.decode("ascii")
    except UnicodeDecodeError:
        raise MessageError("opponents: not ASCII text") from None
    value = literal(text, "opponents")
    try:
        return OPPONENTS.validate_python(value)
    except ValidationError as exc:
        raise _first_error("opponents", exc) from None


_SPECIAL = re.compile(rb"[\[\]{}\"'\\]")


class ReplyReader:
    """Finds where a JSON or Python-literal reply ends: when its outer brackets close.

    ``feed`` returns the whole reply's bytes once complete (None until then); text after it
    is kept for ``rest``. Strings (single or double quoted, with escapes) are skipped; a
    reply that does not start with ``{`` or ``[``, or grows over ``limit``, is refused.
    """

    def __init__(self, limit: int = MAX_REPLY) -> None:
        self.limit = limit
        self.buf = bytearray()
        self._pos = 0
        self._depth = 0
        self._quote: int | None = None
        self._started = False

    def feed(self, data: bytes) -> bytes | None:
        """Add bytes; the complete reply, or None while it is incomplete."""
        self.buf += data
        end = self._scan()
        if end is None:
            if len(self.buf) > self.limit:
                raise MessageError(f"reply over the {self.limit}-byte limit")
            return None
        reply, rest = bytes(self.buf[:end]), bytes(self.buf[end:])
        self.__init__(self.limit)  # type: ignore[misc]
        self.buf += rest
        return reply

    def _scan(self) -> int | None:
        buf = self.buf
        if not self._started:
            stripped = len(buf) - len(buf.lstrip())
            if stripped == len(buf):
                return None
            if buf[stripped] not in b"{[":
                raise MessageError(f"reply starts with {bytes(buf[stripped : stripped + 12])!r}")
            self._started = True
            self._pos = stripped
        pos = self._pos
        while (m := _SPECIAL.search(buf, pos)) is not None:
            ch, pos = buf[m.start()], m.start() + 1
            if self._quote is not None:
                if ch == 0x5C:  # backslash: skip the escaped byte
                    if pos >= len(buf):
                        self._pos = m.start()
                        return None
                    pos += 1
                elif ch == self._quote:
                    self._quote = None
                continue
            if ch in b"\"'":
                self._quote = ch
            elif ch in b"{[":
                self._depth += 1
            elif ch in b"}]":
                self._depth -= 1
                if self._depth == 0:
                    return pos
        self._pos = len(buf)
        return None


class FramingError(MessageError):
    """The opponents' stream lost its framing: reconnect to resync."""


class OpponentStream:
    """Splits the opponents' TCP stream: the count, then ``<length>HEADER-END<payload>`` frames.

    ``feed`` returns how many frames completed and the newest complete payload (bytes, not yet
    parsed: the plugin sends frames without pause, and only the newest matters). The count is
    known after the first frame (``count``): its digits run into the first length, so the
    first payload is measured by its own brackets, its length's digits taken off the end, and
    what is left is the count. A header that is not digits and the mark, a length over
    ``max_frame`` or a payload that does not close where its length says raise
    ``FramingError``.
    """

    def __init__(self, max_frame: int = MAX_FRAME) -> None:
        self.max_frame = max_frame
        self.count: int | None = None
        self._buf = bytearray()
        self._window = len(str(max_frame)) * 2 + len(FRAME_MARK)

    def feed(self, data: bytes) -> tuple[int, bytes | None]:
        """Add received bytes; (frames completed, the newest complete payload or None)."""
        buf = self._buf
        buf += data
        frames, newest, pos = 0, None, 0
        try:
            while pos < len(buf):
                found = self._frame_at(pos)
                if found is None:
                    break
                start, length = found
                frames += 1
                newest = (start, length)
                pos = start + length
        finally:
            payload = None if newest is None else bytes(buf[newest[0] : newest[0] + newest[1]])
            del buf[:pos]
        return frames, payload

    def _frame_at(self, pos: int) -> tuple[int, int] | None:
        """(payload start, length) of the frame at ``pos``; None while it is incomplete."""
        buf = self._buf
        mark = buf.find(FRAME_MARK, pos, pos + self._window)
        if mark < 0:
            head = bytes(buf[pos : pos + self._window])
            rest = head.lstrip(b"0123456789")
            too_long = len(head) - len(rest) > self._window - len(FRAME_MARK)
            if too_long or not FRAME_MARK.startswith(rest):
                raise FramingError(f"garbled frame header {head[:24]!r}")
            return None
        digits = bytes(buf[pos:mark])
        if not digits.isdigit():
            raise FramingError(f"frame header {digits[:24]!r} is not a number")
        start = mark + len(FRAME_MARK)
        if self.count is None:
            length = self._first_length(digits, start)
            return None if length is None else (start, length)
        length = int(digits)
        if length > self.max_frame:
            raise FramingError(f"frame of {length} bytes is over the {self.max_frame} limit")
        if len(buf) < start + length:
            return None
        if not (buf[start] == 0x5B and buf[start + length - 1] == 0x5D):  # [ ... ]
            raise FramingError("a frame's payload does not end where its length says")
        return start, length

    def _first_length(self, digits: bytes, start: int) -> int | None:
        """The first payload's length (setting ``count``), None while it is incomplete."""
        reader = ReplyReader(self.max_frame)
        try:
            payload = reader.feed(bytes(self._buf[start:]))
        except MessageError as exc:
            raise FramingError(f"first opponents frame: {exc}") from None
        if payload is None:
            return None
        length = str(len(payload)).encode()
        if not (digits.endswith(length) and len(digits) > len(length)):
            raise FramingError(
                f"count and length {digits[:24]!r} do not fit a {len(payload)}-byte payload"
            )
        count = int(digits[: -len(length)])
        if count > MAX_OPPONENTS:
            raise FramingError(f"{count} opponents is over the {MAX_OPPONENTS} limit")
        self.count = count
        return len(payload)

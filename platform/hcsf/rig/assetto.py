"""The Assetto Corsa rig: an adapter for the plugin of shared/docs/assetto-corsa-protocol.md.

Three sockets to the plugin: the ego channel (UDP: ``connect`` / ``identified``, one
JSON state per plugin tick, one JSON control reply per ``apply``), the opponents'
stream (TCP: a count, then ``<length>HEADER-END<payload>`` frames) and the management
port (TCP, one command per connection: ``reset``, ``get_static_info``,
``get_track_info``). Every message is parsed as JSON and validated
(``hcsf.rig.ac_messages``), never evaluated.

Stale state never reaches the filter: a state is delivered only if its ``steps`` counter
is above every one seen since the last connect (the plugin restarts it at 0 on each
``connect``); older ones are dropped as ``late``, repeats as ``duplicates``, gaps counted
as ``lost``, bad messages as ``rejected`` (``AcCounters``). ``observe`` waits for a
fresh state up to ``state_timeout`` and then raises ``RigNotResponding``. ``reset``
asks the plugin to reset the car, then reconnects the ego channel on a new socket (so
that no datagram of the old connection can arrive after it) and sends two neutral steps,
as the stock client does.

Only the live loop uses this rig; it waits on sockets (and, in ``reset``, for the
plugin's reconnect delay), which a simulated study never calls.
"""

from __future__ import annotations

import contextlib
import select
import socket
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from hcsf.rig import ac_messages as msg
from hcsf.rig.ac_observation import AcFrame, ObservationStack
from hcsf.rig.base import Pose, RigNotResponding, RigProtocolError, RigState, Telemetry
from hcsf.sim.controls import NEUTRAL, apply_increment, check_action
from hcsf.sim.core import racing_line
from hcsf.sim.follower import CarView
from hcsf.sim.raceline import RacingLine
from hcsf.sim.track import Track, TrackError
from hcsf.sim.vehicle import GT3, ROADSTER, VehicleParams


@dataclass(frozen=True)
class AcConfig:
    """Where the plugin listens and how long the adapter waits (seconds)."""

    host: str = "127.0.0.1"
    ego_port: int = 2345
    opponents_port: int = 2346
    management_port: int = 2347
    control_hz: float = 30.0
    state_timeout: float = 0.5  # longest wait for a fresh state in observe
    connect_timeout: float = 5.0  # longest wait for "identified" (connect is resent)
    connect_retry: float = 0.25  # resend "connect" this often until identified
    reconnect_delay: float = 1.0  # wait after "reset" before reconnecting (stock client: ~1 s)
    management_timeout: float = 5.0
    opponent_timeout: float = 1.0  # longest silence of the opponents' stream (when it has any)
    stationary_speed: float = 1.0  # m/s: slower than this for stationary_seconds ...
    stationary_seconds: float = 10.0  # ... is the stock environment's "standing still"
    ego: VehicleParams = GT3
    opponent: VehicleParams = ROADSTER
    line_grip: float = 0.95


@dataclass
class AcCounters:
    """What the adapter saw on its sockets since it was made (never reset)."""

    received: int = 0  # datagrams on the ego channel
    accepted: int = 0  # fresh states (steps above every one seen)
    delivered: int = 0  # states observe returned (accepted ones may be superseded)
    lost: int = 0  # steps skipped and not (yet) arrived
    late: int = 0  # states older than one already seen: dropped
    duplicates: int = 0  # states with steps already seen: dropped
    rejected: int = 0  # datagrams that were not a valid message
    opponent_frames: int = 0
    opponent_rejected: int = 0  # bad opponent frames (garbled framing: stream reconnected)
    timeouts: int = 0  # observe found no fresh state in time
    reconnects: int = 0
    last_rejection: str = ""
    reasons: deque[str] = field(default_factory=lambda: deque(maxlen=20))

    def reject(self, reason: str, opponent: bool = False) -> None:
        """Count one rejected message and keep its reason (the last 20)."""
        if opponent:
            self.opponent_rejected += 1
        else:
            self.rejected += 1
        self.last_rejection = reason
        self.reasons.append(reason)


class _Sequencer:
    """Sorts a connection's datagrams into fresh, late, duplicate and lost by ``steps``."""

    MEMORY = 512

    def __init__(self, counters: AcCounters) -> None:
        self.counters = counters
        self.newest: int | None = None
        self._seen: deque[int] = deque(maxlen=self.MEMORY)
        self._missing: set[int] = set()

    def fresh(self, steps: int) -> bool:
        """Whether a state with this ``steps`` is newer than all seen (counting the rest)."""
        c = self.counters
        if self.newest is None or steps > self.newest:
            if self.newest is not None and steps > self.newest + 1:
                skipped = range(max(self.newest + 1, steps - self.MEMORY), steps)
                self._missing.update(skipped)
                c.lost += steps - self.newest - 1
            self.newest = steps
            self._seen.append(steps)
            self._trim()
            return True
        if steps in self._missing:
            self._missing.discard(steps)
            c.lost -= 1
            c.late += 1
            self._seen.append(steps)
        elif steps == self.newest or steps in self._seen:
            c.duplicates += 1
        else:
            c.late += 1
        return False

    def _trim(self) -> None:
        if self.newest is not None and len(self._missing) > self.MEMORY:
            floor = self.newest - self.MEMORY
            self._missing = {s for s in self._missing if s >= floor}


class AssettoCorsaRig:
    """The ego car in Assetto Corsa through the plugin's sockets.

    Parameters
    ----------
    config : hosts, ports and timeouts (``AcConfig``).
    track : the circuit in AC's frame (e.g. ``load_track("ac_ks_silverstone-gp.csv")``);
        by default it is built from the plugin's ``get_track_info`` answer.
    """

    def __init__(self, config: AcConfig | None = None, track: Track | None = None) -> None:
        self.config = cfg = config or AcConfig()
        self.control_hz = cfg.control_hz
        self.counters = AcCounters()
        try:
            self.static_info = msg.parse_static_info(self._management("get_static_info"))
        except msg.MessageError as exc:
            raise RigProtocolError(f"get_static_info: {exc}") from None
        self.track = track or self._fetch_track()
        self.line: RacingLine = racing_line(self.track, cfg.ego, cfg.line_grip)
        self._stack = ObservationStack(self.track, self.line, cfg.ego, cfg.opponent)
        self._controls = NEUTRAL.copy()
        self._seq = 0
        self._t0 = time.monotonic()
        self._ego: socket.socket | None = None
        self._opp: socket.socket | None = None
        self._opp_reader = msg.FrameReader()
        self._opp_count: int | None = None
        self._opponents: list[msg.OpponentState] = []
        self._closed = False
        self._returned = 0
        self._opp_retry_at = 0.0
        self._opp_time = time.monotonic()
        try:
            self._connect_opponents()
            self._wait_opponent_count()
            self._connect_ego()
            self._state, self._frame = self._first_state()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------ interface
    def observe(self) -> RigState:
        """The newest state not returned before; waits up to state_timeout for one.

        States that arrived since the last call are all pushed onto the observation stack;
        only the newest is returned. The first call after construction returns the first
        state unless a newer one has arrived.

        Raises
        ------
        RigNotResponding
            No fresh state within ``state_timeout``, or the plugin sent ``disconnect``.
        """
        self._check_open()
        fresh = self._drain()
        if fresh is not None:
            self._state, self._frame = fresh
        if self._state.seq == self._returned:
            self._state, self._frame = self._wait_fresh(self.config.state_timeout)
        self._check_opponents_fresh()
        return self._deliver()

    def apply(self, action: ArrayLike) -> None:
        """Move the controls by one increment (rate-limited, NaN refused) and send them."""
        self._check_open()
        a = check_action(action, 1)[0]
        self._controls = apply_increment(self._controls, a, self.control_hz)
        self._send_controls()

    def reset(self) -> RigState:
        """Reset the car in AC (closest point of the reference path), reconnect, first state."""
        self._check_open()
        self._management("reset", answer=False)
        self._close_ego()
        time.sleep(self.config.reconnect_delay)  # the plugin's reset takes about a second
        self.counters.reconnects += 1
        self._controls = NEUTRAL.copy()
        self._stack.reset()
        self._connect_ego()
        for _ in range(2):  # two neutral steps, as the stock client sends
            self._send_controls()
        self._state, self._frame = self._first_state()
        self._check_opponents_fresh()
        return self._deliver()

    def telemetry(self) -> Telemetry:
        """Pose, speed, controls, margin, laps and the nearest opponent of the latest state."""
        f, st = self._frame, self._state
        opponent, opponent_speed = None, None
        if f.opponent is not None:
            o = f.opponent
            opponent = Pose(o.world_position[0], o.world_position[1], o.yaw)
            opponent_speed = o.speedKMH / 3.6
        c = st.controls
        return Telemetry(
            seq=st.seq,
            time=st.time,
            pose=Pose(f.x, f.y, f.yaw),
            speed=st.speed,
            controls=(float(c[0]), float(c[1]), float(c[2])),
            margin=st.margin,
            lap=st.lap,
            lap_time=st.lap_time,
            progress=st.progress,
            opponent=opponent,
            opponent_speed=opponent_speed,
        )

    @property
    def plugin_steps(self) -> int:
        """The plugin's ``steps`` counter of the latest state (restarts at 0 on a connect)."""
        return self._frame.steps

    def car_view(self) -> CarView:
        """What a synthetic driver sees of the AC car (arrays of one car)."""
        f, p, track = self._frame, self.config.ego, self.track
        one = lambda v: np.array([float(v)])  # noqa: E731
        if f.opponent is None:
            opp_ds, opp_n, opp_v = np.inf, 0.0, 0.0
        else:
            half = track.length / 2
            opp_ds = (f.opponent_s - f.s + half) % track.length - half
            opp_n, opp_v = f.opponent_n, f.opponent.speedKMH / 3.6
        heading = track.heading[f.index]
        return CarView(
            x=one(f.x), y=one(f.y), yaw=one(f.yaw), speed=one(f.speed), vx=one(f.vx),
            vy=one(f.vy), yaw_rate=one(f.yaw_rate), s=one(f.s), n=one(f.n),
            heading_error=one((f.yaw - heading + np.pi) % (2 * np.pi) - np.pi),
            steer=one(self._controls[0]), throttle=one(self._controls[1]),
            brake=one(self._controls[2]), wheelbase=one(p.wheelbase),
            max_steer=one(p.max_steer), time=one(self._state.time),
            opp_ds=one(opp_ds), opp_n=one(opp_n), opp_speed=one(opp_v),
        )  # fmt: skip

    def close(self) -> None:
        """Send ``disconnect`` and close every socket (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._ego is not None:
            self._close_ego()
        if self._opp is not None:
            self._opp.close()
            self._opp = None

    def __enter__(self) -> AssettoCorsaRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ ego channel
    def _connect_ego(self) -> None:
        """A new UDP socket to the plugin; ``connect`` resent until ``identified``."""
        cfg = self.config
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.connect((cfg.host, cfg.ego_port))  # only the plugin's datagrams reach us
        sock.setblocking(False)
        self._ego = sock
        self._sequencer = _Sequencer(self.counters)
        self._peer_disconnected = False
        self._stationary_since: float | None = None
        self._last_lap: int | None = None
        self._lap_start = 0.0
        deadline = time.monotonic() + cfg.connect_timeout
        while True:
            self._send_text(msg.CONNECT)
            until = min(time.monotonic() + cfg.connect_retry, deadline)
            while time.monotonic() < until:
                if not self._readable(until - time.monotonic()):
                    continue
                data = self._recv()
                if data is None:
                    continue
                if data == msg.IDENTIFIED.encode():
                    return
                self.counters.received += 1
                self.counters.reject("state or text before identified: ignored")
            if time.monotonic() >= deadline:
                raise RigNotResponding(
                    f"Assetto Corsa at {cfg.host}:{cfg.ego_port} did not answer 'connect' "
                    f"within {cfg.connect_timeout:g} s"
                )

    def _first_state(self) -> tuple[RigState, AcFrame]:
        """The first fresh state that knows the opponents (if the race has any)."""
        cfg = self.config
        deadline = time.monotonic() + cfg.connect_timeout
        while True:
            fresh = self._wait_fresh(cfg.connect_timeout)
            if not self._opp_count or self._opponents:
                return fresh
            if time.monotonic() > deadline:
                raise RigNotResponding(
                    f"the opponents' stream at {cfg.host}:{cfg.opponents_port} sent no "
                    f"opponents within {cfg.connect_timeout:g} s"
                )

    def _wait_opponent_count(self) -> None:
        """Read the opponents' stream until its first frame, the count, has come."""
        cfg = self.config
        deadline = time.monotonic() + cfg.connect_timeout
        while self._opp_count is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise RigNotResponding(
                    f"the opponents' stream at {cfg.host}:{cfg.opponents_port} sent no "
                    f"opponent count within {cfg.connect_timeout:g} s"
                )
            if self._opp is not None:
                select.select([self._opp], [], [], left)
            self._read_opponents()

    def _deliver(self) -> RigState:
        """Mark the current state returned and count it."""
        self._returned = self._state.seq
        self.counters.delivered += 1
        return self._state

    def _wait_fresh(self, timeout: float) -> tuple[RigState, AcFrame]:
        """Read everything queued; the newest fresh state, waiting up to ``timeout``."""
        deadline = time.monotonic() + timeout
        while True:
            newest = self._drain()
            if self._peer_disconnected:
                raise RigNotResponding("Assetto Corsa sent 'disconnect': the plugin ended the run")
            if newest is not None:
                return newest
            left = deadline - time.monotonic()
            if left <= 0:
                self.counters.timeouts += 1
                cfg = self.config
                raise RigNotResponding(
                    f"Assetto Corsa at {cfg.host}:{cfg.ego_port} sent no fresh state for "
                    f"{timeout:g} s (last steps {self._sequencer.newest})"
                )
            self._readable(left)

    def _drain(self) -> tuple[RigState, AcFrame] | None:
        """Handle every datagram and opponent byte waiting; the newest fresh state, if any."""
        self._read_opponents()
        newest = None
        while (data := self._recv()) is not None:
            state = self._handle_datagram(data)
            if state is not None:
                newest = self._accept(state)
        return newest

    def _handle_datagram(self, data: bytes) -> msg.EgoState | None:
        """Count and validate one datagram; an ``EgoState`` if it is a fresh one."""
        c = self.counters
        c.received += 1
        try:
            text = msg.decode_text(data)
            if text == msg.DISCONNECT:
                self._peer_disconnected = True
                return None
            if text == msg.IDENTIFIED:  # answer to a resent connect: the plugin restarted steps
                self._sequencer = _Sequencer(c)
                return None
            state = msg.parse_ego_state(text)
        except msg.MessageError as exc:
            c.reject(str(exc))
            return None
        if not self._sequencer.fresh(state.steps):
            return None
        c.accepted += 1
        return state

    def _accept(self, state: msg.EgoState) -> tuple[RigState, AcFrame]:
        """Push a fresh state onto the observation stack; its ``RigState``."""
        now = time.monotonic() - self._t0
        f = self._stack.update(state, self._opponents, self._controls)
        lap_completed = self._last_lap is not None and state.LapCount > self._last_lap
        if self._last_lap is None or lap_completed:
            self._lap_start = now
        self._last_lap = state.LapCount
        if state.speed < self.config.stationary_speed:
            if self._stationary_since is None:
                self._stationary_since = now
        else:
            self._stationary_since = None
        stationary = (
            self._stationary_since is not None
            and now - self._stationary_since >= self.config.stationary_seconds
        )
        last = state.iLastTime
        margin = min(f.edge_distance, f.opponent_distance)
        self._seq += 1
        rig_state = RigState(
            obs=f.obs,
            seq=self._seq,
            time=now,
            margin=margin,
            edge_distance=f.edge_distance,
            opponent_distance=f.opponent_distance,
            speed=state.speed,
            lap=state.LapCount,
            lap_time=now - self._lap_start,
            last_lap_time=last / 1000.0 if last is not None and last > 0 else None,
            lap_completed=lap_completed,
            progress=state.NormalizedSplinePosition,
            failure=margin < 0.0,
            collision=f.opponent_distance < 0.0,
            out_of_track=f.edge_distance < 0.0,
            stationary=stationary,
            controls=self._controls.copy(),
        )
        return rig_state, f

    def _send_controls(self) -> None:
        c = self._controls
        reply = msg.Controls(
            steer=float(c[0]),
            acc=float(c[1]),
            brake=float(c[2]),
            server_steps=self._sequencer.newest or 0,
        )
        self._send_text(reply.model_dump_json())

    def _send_text(self, text: str) -> None:
        assert self._ego is not None
        try:
            self._ego.send(text.encode())
        except OSError as exc:
            raise RigNotResponding(f"cannot send to Assetto Corsa: {exc}") from None

    def _recv(self) -> bytes | None:
        """One datagram, or None when none is waiting (or the port is unreachable)."""
        assert self._ego is not None
        try:
            return self._ego.recv(msg.MAX_DATAGRAM + 1)
        except (BlockingIOError, InterruptedError):
            return None
        except ConnectionRefusedError:  # ICMP port unreachable: nobody listens (yet)
            return None

    def _readable(self, timeout: float) -> bool:
        socks = [s for s in (self._ego, self._opp) if s is not None]
        ready, _, _ = select.select(socks, [], [], max(timeout, 0.0))
        return bool(ready)

    def _close_ego(self) -> None:
        if self._ego is None:
            return
        with contextlib.suppress(OSError):
            self._ego.send(msg.DISCONNECT.encode())
        self._ego.close()
        self._ego = None

    # ---------------------------------------------------------- opponents
    def _connect_opponents(self) -> None:
        cfg = self.config
        try:
            sock = socket.create_connection(
                (cfg.host, cfg.opponents_port), timeout=cfg.management_timeout
            )
        except OSError as exc:
            raise RigNotResponding(
                f"cannot reach the opponents' stream at {cfg.host}:{cfg.opponents_port}: {exc}"
            ) from None
        sock.setblocking(False)
        self._opp = sock
        self._opp_reader = msg.FrameReader()
        self._opp_count = None

    def _read_opponents(self) -> None:
        """Read the opponents' stream; the latest valid frame replaces the opponents."""
        if self._opp is None:
            if time.monotonic() < self._opp_retry_at:
                return
            self._reconnect_opponents()
            if self._opp is None:
                return
        while True:
            try:
                data = self._opp.recv(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                data = b""
            if not data:  # the plugin closed the stream: reconnect once per drain
                self._opp.close()
                self._opp = None
                self._reconnect_opponents()
                return
            try:
                payloads = self._opp_reader.feed(data)
            except msg.FramingError as exc:
                self.counters.reject(str(exc), opponent=True)
                self._opp.close()
                self._opp = None
                self._reconnect_opponents()
                return
            for payload in payloads:
                self._handle_opponent_payload(payload)

    def _handle_opponent_payload(self, payload: bytes) -> None:
        try:
            if self._opp_count is None:
                self._opp_count = msg.parse_opponent_count(payload)
                self._opp_time = time.monotonic()
                return
            opponents = msg.parse_opponents(payload)
        except msg.MessageError as exc:
            self.counters.reject(str(exc), opponent=True)
            return
        self.counters.opponent_frames += 1
        self._opponents = opponents
        self._opp_time = time.monotonic()

    def _check_opponents_fresh(self) -> None:
        """Raise if the opponents' stream, which has opponents, went silent (stale margins)."""
        if not self._opp_count:
            return
        silent = time.monotonic() - self._opp_time
        if silent > self.config.opponent_timeout:
            self.counters.timeouts += 1
            cfg = self.config
            raise RigNotResponding(
                f"the opponents' stream at {cfg.host}:{cfg.opponents_port} sent nothing "
                f"valid for {silent:.2f} s"
            )

    def _reconnect_opponents(self) -> None:
        try:
            self._connect_opponents()
        except RigNotResponding:
            self._opp = None  # keep the last opponents; retried a second later
            self._opp_retry_at = time.monotonic() + 1.0

    # --------------------------------------------------------- management
    def _management(self, command: str, answer: bool = True) -> str:
        """One command on its own TCP connection; the answer text (read to the end)."""
        cfg = self.config
        where = f"{cfg.host}:{cfg.management_port}"
        try:
            with socket.create_connection(
                (cfg.host, cfg.management_port), timeout=cfg.management_timeout
            ) as sock:
                sock.sendall(command.encode())
                if not answer:
                    return ""
                sock.shutdown(socket.SHUT_WR)
                chunks, size = [], 0
                while chunk := sock.recv(65536):
                    size += len(chunk)
                    if size > msg.MAX_FRAME * 8:
                        raise RigProtocolError(f"'{command}' answer from {where} is too long")
                    chunks.append(chunk)
        except TimeoutError:
            raise RigNotResponding(f"Assetto Corsa at {where} did not answer '{command}'") from None
        except OSError as exc:
            raise RigNotResponding(f"cannot reach Assetto Corsa at {where}: {exc}") from None
        try:
            return msg.decode_text(b"".join(chunks), msg.MAX_FRAME * 8)
        except msg.MessageError as exc:
            raise RigProtocolError(f"'{command}' answer: {exc}") from None

    def _fetch_track(self) -> Track:
        """The circuit from ``get_track_info`` (borders; the fast lane as reference path)."""
        try:
            info = msg.parse_track_info(self._management("get_track_info"))
        except msg.MessageError as exc:
            raise RigProtocolError(f"get_track_info: {exc}") from None
        left, right = np.array(info.left_lane), np.array(info.right_lane)
        if left.shape != right.shape:
            raise RigProtocolError("get_track_info: left and right borders differ in length")
        centre = 0.5 * (left + right)
        half = 0.5 * np.hypot(*(left - right).T)
        name = self.static_info.TrackName
        if self.static_info.TrackConfiguration:
            name += f"-{self.static_info.TrackConfiguration}"
        try:
            return Track(
                centre[:, 0], centre[:, 1], half, half, name=name,
                reference_xy=np.array(info.fast_lane),
            )  # fmt: skip
        except (TrackError, ValueError) as exc:
            raise RigProtocolError(f"get_track_info: not a usable track: {exc}") from None

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the Assetto Corsa rig is closed")

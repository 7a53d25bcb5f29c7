"""The Assetto Corsa rig: an adapter for assetto_corsa_gym's plugin (``sensors_par``).

The plugin's own code is the specification (shared/docs/assetto-corsa-protocol.md); this
adapter is tested against it, run unmodified under CPython with stand-ins for the game
(tests/rig/ac_game/). Three sockets:

- management (TCP): one persistent connection (``hcsf.rig.ac_management``): ``get_config``
  (a Python literal: the plugin's rate, ``ego_sampling_freq``), ``get_static_info``,
  ``get_track_info`` when no track is given, ``reset``.
- opponents (TCP): opened by the plugin only when the race has opponents, so optional: a
  refused connection is a race without them. The stream is split by
  ``ac_messages.OpponentStream`` and only the newest frame of each read is parsed.
- ego (UDP): ``connect`` / ``identified``, then one JSON state every
  ``sampling_freq // ego_sampling_freq`` game frames; ``apply`` answers each state with the
  tick's control (``ac_messages.control_reply``), which the plugin's vJoy applies. The plugin
  reads controls only when its config runs vJoy on the server side
  (``vjoy_executed_by_server``, with ``sampling_freq = 100``): a plugin that ignores them is
  refused at connect. Nothing else is sent but ``connect`` and ``disconnect``: any datagram
  the plugin cannot parse, or a control before its ``connect``, ends its ego thread for good.

Stale state never reaches the filter: a state is delivered only if its ``steps`` counter
is above every one seen since the last ``identified`` (the plugin restarts it at 0 on each
``connect``); older ones are dropped as ``late``, repeats as ``duplicates``, gaps counted
as ``lost``, bad messages as ``rejected`` (``AcCounters``). ``observe`` waits for a fresh
state up to ``state_timeout``; when none came it resends ``connect`` (the plugin forgets its
client when it restarts) and raises ``RigNotResponding``, and the next ``observe`` resumes as
soon as the plugin answers again. After a new ``identified`` that the adapter did not cause
by ``reset``, it checks that the plugin still runs the same track at the same rate, and
looks for the opponents' stream again (opponents join only with a plugin restart: the
plugin lists them once, in ``acMain``).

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
from hcsf.rig.ac_management import Management
from hcsf.rig.ac_observation import AcFrame, ObservationStack
from hcsf.rig.base import Pose, RigNotResponding, RigProtocolError, RigState, Telemetry
from hcsf.sim.controls import NEUTRAL, apply_increment, check_action
from hcsf.sim.core import racing_line
from hcsf.sim.follower import CarView
from hcsf.sim.raceline import RacingLine
from hcsf.sim.track import Track, TrackError
from hcsf.sim.vehicle import GT3, ROADSTER, VehicleParams

#: Where each rate is set, for the line that refuses a session whose rates differ.
RATE_ORIGIN = "the plugin's ego_sampling_freq, plugin/sensors_par/config.py"
#: Bytes the opponents' socket buffers: the plugin sends frames without pause, so a small
#: buffer holds it back instead of queueing old frames.
OPPONENT_BUFFER = 1 << 15
#: Bytes the ego socket buffers: a few seconds of states (2-4 kB each) across a stall.
EGO_BUFFER = 1 << 20
#: The config lines that make the plugin apply controls, for the line that refuses one that
#: ignores them (docs/rig.md, "Controls reach the game").
CONTROLS_ORIGIN = "apps/python/sensors_par/config.py"
CONTROLS_FIX = (
    f"set vjoy_executed_by_server = True and sampling_freq = 100 in {CONTROLS_ORIGIN} and cap "
    "the game at 100 fps (docs/rig.md, Controls reach the game)"
)
#: What the car is left with when the adapter closes: wheel centred, throttle released,
#: brake pressed (the plugin holds the last control it applied).
RELEASED = (0.0, -1.0, 1.0)


@dataclass(frozen=True)
class AcConfig:
    """Where the plugin listens and how long the adapter waits (seconds)."""

    host: str = "127.0.0.1"
    ego_port: int = 2345
    opponents_port: int = 2346
    management_port: int = 2347
    state_timeout: float = 0.5  # longest wait for a fresh state in observe; then connect is resent
    connect_timeout: float = 5.0  # at start: longest wait for "identified" and the first state
    connect_retry: float = 0.5  # resend "connect" this often while unanswered (plugin: 0.1 s pause)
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
    sent_by_plugin: int = 0  # states the plugin sent (its steps counter, summed over links)
    connects: int = 0  # "connect" datagrams sent
    links: int = 0  # "identified" received: the first link, resets, restarts
    resumes: int = 0  # links after the plugin stopped answering or restarted
    opponent_frames: int = 0  # frames read on the opponents' stream (only the newest parsed)
    opponent_rejected: int = 0  # bad opponent frames (garbled framing: stream reconnected)
    timeouts: int = 0  # observe found no fresh state in time
    reconnects: int = 0  # resets (a new ego socket)
    controls_sent: int = 0  # control replies (one per apply on a live link)
    controls_withheld: int = 0  # applies with no live link: nothing sent (the plugin may be new)
    out_of_sync: int = 0  # replies the plugin found late (its total_errors_out_of_sync, summed)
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
    track : the circuit in the plugin's plane (e.g. ``load_track("ac_ks_silverstone-gp.csv")``);
        by default it is built from the plugin's ``get_track_info`` answer.

    ``control_hz`` is the plugin's state rate (``get_config``); the session runner refuses a
    protocol at another rate. ``rate_origin`` says where it is set.
    """

    rate_origin = RATE_ORIGIN
    paces_ticks = True
    """``observe`` waits for the plugin's next state, and a control must reach the plugin before
    it sends the next one: the session's clock is paced by the rig (``hcsf.study.clock.PacedClock``)."""

    def __init__(self, config: AcConfig | None = None, track: Track | None = None) -> None:
        self.config = cfg = config or AcConfig()
        self.counters = AcCounters()
        self._management = Management(cfg.host, cfg.management_port, cfg.management_timeout)
        self._ego: socket.socket | None = None
        self._opp: socket.socket | None = None
        self._closed = False
        try:
            self.plugin_config = self._read_config()
            self.control_hz = self.plugin_config.state_hz
            self.static_info = self._read_static_info()
            self.track = track or self._fetch_track()
        except BaseException:
            self.close()
            raise
        self.line: RacingLine = racing_line(self.track, cfg.ego, cfg.line_grip)
        self._stack = ObservationStack(self.track, self.line, cfg.ego, cfg.opponent)
        self._stack.warm_up()  # the track's distance grid and kernels, before states queue
        self._controls = NEUTRAL.copy()
        self._seq = 0
        self._t0 = time.monotonic()
        self._returned = 0
        self._opp_stream = msg.OpponentStream()
        self._opponents: list[msg.OpponentState] = []
        self._opp_expected = False
        self._opp_time = time.monotonic()
        self._opp_retry_at = 0.0
        self._resetting = False
        self._ever_identified = False
        self._refusal: RigProtocolError | None = None
        self._recheck = False
        self._plugin_out_of_sync = 0
        try:
            self._probe_opponents()
            self._open_ego()
            self._state, self._frame = self._first_state()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------ interface
    def observe(self) -> RigState:
        """The newest state not returned before; waits up to state_timeout for one.

        States that arrived since the last call are all pushed onto the observation stack;
        only the newest is returned.

        Raises
        ------
        RigNotResponding
            No fresh state within ``state_timeout`` (``connect`` is resent: call again to
            resume once the plugin answers), or the plugin said ``disconnect``.
        RigProtocolError
            The plugin came back with another track or rate.
        """
        self._check_open()
        if self._refusal is not None:
            raise self._refusal
        fresh = self._drain()
        if fresh is not None:
            self._state, self._frame = fresh
        if self._state.seq == self._returned:
            self._state, self._frame = self._wait_fresh(self.config.state_timeout)
        if self._recheck:
            self._check_resumed()
        self._check_opponents_fresh()
        return self._deliver()

    def apply(self, action: ArrayLike) -> None:
        """Move the controls by one increment (rate-limited, NaN refused) and send them.

        The control answers the state ``observe`` last returned (its ``steps`` as
        ``server_steps``); the plugin's vJoy applies it. It is withheld (counted) when that
        state is older than ``state_timeout``: the link may be gone, and a control reaching a
        restarted plugin before its ``connect`` would end its ego thread.
        """
        self._check_open()
        a = check_action(action, 1)[0]
        self._controls = apply_increment(self._controls, a, self.control_hz)
        if self._send_controls(self._controls):
            self.counters.controls_sent += 1
        else:
            self.counters.controls_withheld += 1

    def reset(self) -> RigState:
        """Reset the car in AC, reconnect on a new socket, the first state after it."""
        self._check_open()
        self._management.request("reset")
        self._close_ego()
        time.sleep(self.config.reconnect_delay)  # the stock client waits a second too
        self.counters.reconnects += 1
        self._controls = NEUTRAL.copy()
        self._stack.reset()
        self._resetting = True
        self._open_ego()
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

    @property
    def opponent_count(self) -> int:
        """Opponents in the race, as the plugin's stream said (0 without a stream)."""
        return (self._opp_stream.count or 0) if self._opp_expected else 0

    def close(self) -> None:
        """Leave the car braked, send ``disconnect`` and close every socket (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._ego is not None and hasattr(self, "_frame"):
            with contextlib.suppress(RigNotResponding, ValueError):
                self._send_controls(np.array(RELEASED))
        self._close_ego()
        self._close_opponents()
        self._management.close()

    def __enter__(self) -> AssettoCorsaRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ management
    def _read_config(self, retry_for: float = 0.0) -> msg.PluginConfig:
        """``get_config``: the plugin's rates, refused when its rate is not what it says."""
        try:
            config = msg.parse_config(self._management.request("get_config", retry_for=retry_for))
        except msg.MessageError as exc:
            raise RigProtocolError(str(exc)) from None
        if not np.isclose(config.state_hz, config.ego_sampling_freq):
            raise RigProtocolError(
                f"the plugin's ego_sampling_freq {config.ego_sampling_freq:g} Hz does not divide "
                f"its sampling_freq {config.sampling_freq:g} Hz: it sends a state every "
                f"{int(config.sampling_freq // config.ego_sampling_freq)} frames, "
                f"{config.state_hz:g} per second (plugin/sensors_par/config.py)"
            )
        if not config.vjoy_executed_by_server:
            raise RigProtocolError(
                "the plugin ignores controls (vjoy_executed_by_server is False): " + CONTROLS_FIX
            )
        if config.sampling_freq != 100:
            raise RigProtocolError(
                f"the plugin runs vJoy at sampling_freq {config.sampling_freq:g}, which its "
                f"server-side vJoy requires at 100: {CONTROLS_FIX}"
            )
        return config

    def _read_static_info(self, retry_for: float = 0.0) -> msg.StaticInfo:
        try:
            return msg.parse_static_info(
                self._management.request("get_static_info", retry_for=retry_for)
            )
        except msg.MessageError as exc:
            raise RigProtocolError(f"get_static_info: {exc}") from None

    def _check_resumed(self) -> None:
        """After a restart: the same race (else refused for good), the opponents' stream again."""
        try:
            self._check_same_race()
        except RigProtocolError as exc:
            self._refusal = exc  # every later observe refuses too: the session cannot go on
            raise
        self._recheck = False
        if self._opp is None:
            self._probe_opponents()
            self._wait_opponents()

    def _wait_opponents(self) -> None:
        """Read the opponents' stream (if the race has one) until its first valid frame."""
        cfg = self.config
        deadline = time.monotonic() + cfg.connect_timeout
        while self._opp_expected and not self._opponents:
            if time.monotonic() > deadline:
                raise RigNotResponding(
                    f"the opponents' stream at {cfg.host}:{cfg.opponents_port} sent no "
                    f"opponents within {cfg.connect_timeout:g} s"
                )
            time.sleep(0.01)
            self._read_opponents()

    def _check_same_race(self) -> None:
        """After a restart: the same track and rate as at start, or a protocol error."""
        retry = self.config.management_timeout
        config, info = self._read_config(retry), self._read_static_info(retry)
        if not np.isclose(config.state_hz, self.control_hz):
            raise RigProtocolError(
                f"the plugin came back at {config.state_hz:g} Hz, the session runs at "
                f"{self.control_hz:g} Hz ({RATE_ORIGIN})"
            )
        if info.track_full_name != self.static_info.track_full_name:
            raise RigProtocolError(
                f"the plugin came back on {info.track_full_name}, the session drives "
                f"{self.static_info.track_full_name}"
            )

    # ------------------------------------------------------------ ego channel
    def _open_ego(self) -> None:
        """A new UDP socket to the plugin; ``connect`` sent (resent until ``identified``)."""
        cfg = self.config
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, EGO_BUFFER)
        sock.connect((cfg.host, cfg.ego_port))  # only the plugin's datagrams reach us
        sock.setblocking(False)
        self._ego = sock
        self._sequencer = _Sequencer(self.counters)
        self._identified = False
        self._identified_at = -np.inf
        self._peer_disconnected = False
        self._stationary_since: float | None = None
        self._last_lap: int | None = None
        self._lap_start = 0.0
        self._link_steps = 0
        self._state_at = -np.inf
        self._send_connect()

    def _send_controls(self, controls: np.ndarray) -> bool:
        """The control for the last returned state, if it is recent on a live link."""
        fresh = time.monotonic() - self._state_at <= self.config.state_timeout
        if self._ego is None or not self._identified or not fresh:
            return False
        c = (float(controls[0]), float(controls[1]), float(controls[2]))
        self._send_text(msg.control_reply(c, self._frame.steps))
        return True

    def _send_connect(self) -> None:
        self._connect_sent = time.monotonic()
        self.counters.connects += 1
        self._send_text(msg.CONNECT)

    def _first_state(self) -> tuple[RigState, AcFrame]:
        """The first fresh state after ``identified`` that knows the opponents (if any)."""
        cfg = self.config
        deadline = time.monotonic() + cfg.connect_timeout
        while True:
            try:
                fresh = self._wait_fresh(max(deadline - time.monotonic(), 0.0), resend=False)
            except RigNotResponding:
                if not self._identified:
                    raise RigNotResponding(
                        f"Assetto Corsa at {cfg.host}:{cfg.ego_port} did not answer 'connect' "
                        f"within {cfg.connect_timeout:g} s"
                    ) from None
                raise
            if not self._opp_expected or self._opponents:
                return fresh
            if time.monotonic() > deadline:
                raise RigNotResponding(
                    f"the opponents' stream at {cfg.host}:{cfg.opponents_port} sent no "
                    f"opponents within {cfg.connect_timeout:g} s"
                )

    def _deliver(self) -> RigState:
        """Mark the current state returned and count it."""
        self._state_at = self._received_at
        self._returned = self._state.seq
        self.counters.delivered += 1
        return self._state

    def _wait_fresh(self, timeout: float, resend: bool = True) -> tuple[RigState, AcFrame]:
        """Read everything queued; the newest fresh state, waiting up to ``timeout``.

        ``connect`` is resent every ``connect_retry`` while no link is up, and once more on a
        timeout (``resend``): a restarted plugin has no client until it hears one.
        """
        cfg = self.config
        deadline = time.monotonic() + timeout
        while True:
            newest = self._drain()
            if self._peer_disconnected:
                self._peer_disconnected = False
                self._identified = False
                raise RigNotResponding(
                    f"Assetto Corsa at {cfg.host}:{cfg.ego_port} said 'disconnect': its ego "
                    "thread ended (a datagram it cannot parse ends it); restart the plugin "
                    "(restart the session in Assetto Corsa), the session resumes when it answers"
                )
            if newest is not None:
                return newest
            now = time.monotonic()
            if not self._identified and now - self._connect_sent >= cfg.connect_retry:
                self._send_connect()
            left = deadline - now
            if left <= 0:
                self.counters.timeouts += 1
                # a starting plugin answers "connect" a second before it ticks: no resend then
                starting = self._link_steps == 0 and now - self._identified_at < cfg.connect_timeout
                resent = resend and not starting
                if resent:
                    self._identified = False  # a restarted plugin needs "connect" again
                    self._send_connect()
                raise RigNotResponding(
                    f"Assetto Corsa at {cfg.host}:{cfg.ego_port} sent no fresh state for "
                    f"{timeout:g} s (last steps {self._sequencer.newest})"
                    + ("; 'connect' resent" if resent else "")
                )
            self._readable(min(left, cfg.connect_retry))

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
            if text == msg.IDENTIFIED:
                self._new_link()
                return None
            state = msg.parse_ego_state(text)
        except msg.MessageError as exc:
            c.reject(str(exc))
            return None
        if not self._identified:
            c.reject("a state before 'identified': ignored")
            return None
        if not self._sequencer.fresh(state.steps):
            return None
        c.sent_by_plugin += max(state.steps - self._link_steps, 0)
        late = state.total_errors_out_of_sync  # the plugin's count, restarted by a disconnect
        c.out_of_sync += (
            late - self._plugin_out_of_sync if late >= self._plugin_out_of_sync else late
        )
        self._plugin_out_of_sync = late
        self._link_steps = max(self._link_steps, state.steps)
        c.accepted += 1
        return state

    def _new_link(self) -> None:
        """``identified``: the plugin restarted its counter for us; after a restart, re-check."""
        c = self.counters
        c.links += 1
        # a second "identified" of one outage (two queued connects) is no second resume
        resumed = self._ever_identified and not self._resetting and not self._identified
        self._identified = True
        self._identified_at = time.monotonic()
        self._ever_identified = True
        self._resetting = False
        self._sequencer = _Sequencer(c)
        self._link_steps = 0
        if resumed:
            c.resumes += 1
            self._recheck = True  # done by observe before it delivers a state of this link

    def _accept(self, state: msg.EgoState) -> tuple[RigState, AcFrame]:
        """Push a fresh state onto the observation stack; its ``RigState``."""
        self._received_at = time.monotonic()
        now = self._received_at - self._t0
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

    def _send_text(self, text: str) -> None:
        """Send a text the plugin parses (``connect``, a control, ``disconnect``); a dead port is silence."""
        assert self._ego is not None
        try:
            self._ego.send(text.encode())
        except ConnectionRefusedError:
            return  # ICMP port unreachable: the plugin is down; the silence says the rest
        except OSError as exc:
            raise RigNotResponding(f"cannot send to Assetto Corsa: {exc}") from None

    def _recv(self) -> bytes | None:
        """One datagram, or None when none is waiting (or the port is unreachable)."""
        if self._ego is None:
            return None
        try:
            return self._ego.recv(msg.MAX_DATAGRAM + 1)
        except (BlockingIOError, InterruptedError):
            return None
        except ConnectionRefusedError:  # ICMP port unreachable: nobody listens (yet)
            return None

    def _readable(self, timeout: float) -> bool:
        """Wait for a datagram (the opponents' stream is always readable: read per drain)."""
        if self._ego is None:
            time.sleep(max(timeout, 0.0))
            return False
        ready, _, _ = select.select([self._ego], [], [], max(timeout, 0.0))
        return bool(ready)

    def _close_ego(self) -> None:
        if self._ego is None:
            return
        with contextlib.suppress(OSError):
            self._ego.send(msg.DISCONNECT.encode())
        self._ego.close()
        self._ego = None

    # ---------------------------------------------------------- opponents
    def _probe_opponents(self) -> None:
        """Connect to the opponents' stream if the plugin opened it (a race with opponents)."""
        cfg = self.config
        self._close_opponents()
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, OPPONENT_BUFFER)
            sock.settimeout(cfg.management_timeout)
            sock.connect((cfg.host, cfg.opponents_port))
        except ConnectionRefusedError:
            sock.close()
            self._opp_expected, self._opponents = False, []
            return
        except OSError as exc:
            sock.close()
            raise RigNotResponding(
                f"cannot reach the opponents' stream at {cfg.host}:{cfg.opponents_port}: {exc}"
            ) from None
        sock.setblocking(False)
        self._opp = sock
        self._opp_stream = msg.OpponentStream()
        self._opp_expected = True
        self._opp_time = time.monotonic()

    def _close_opponents(self) -> None:
        if self._opp is not None:
            with contextlib.suppress(OSError):
                self._opp.close()
            self._opp = None

    def _read_opponents(self) -> None:
        """Read the opponents' stream; the newest valid frame replaces the opponents."""
        if self._opp is None:
            if self._opp_expected and time.monotonic() >= self._opp_retry_at:
                self._opp_retry_at = time.monotonic() + 1.0
                self._probe_opponents()
            if self._opp is None:
                return
        frames, newest = 0, None
        for _ in range(4):  # a few buffers a call: the plugin never pauses
            try:
                data = self._opp.recv(OPPONENT_BUFFER)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                data = b""
            if not data:  # the plugin closed the stream (it restarted or ended the race)
                self._close_opponents()
                break
            try:
                n, payload = self._opp_stream.feed(data)
            except msg.FramingError as exc:
                self.counters.reject(str(exc), opponent=True)
                self._close_opponents()  # resynchronised by a new connection
                break
            frames, newest = frames + n, payload or newest
        if newest is not None:
            self.counters.opponent_frames += frames
            self._handle_opponent_payload(newest)

    def _handle_opponent_payload(self, payload: bytes) -> None:
        try:
            opponents = msg.parse_opponents(payload)
        except msg.MessageError as exc:
            self.counters.reject(str(exc), opponent=True)
            return
        self._opponents = opponents
        self._opp_time = time.monotonic()

    def _check_opponents_fresh(self) -> None:
        """Raise if the opponents' stream, which has opponents, went silent (stale margins)."""
        if not self._opp_expected:
            return
        silent = time.monotonic() - self._opp_time
        if silent > self.config.opponent_timeout:
            self.counters.timeouts += 1
            cfg = self.config
            raise RigNotResponding(
                f"the opponents' stream at {cfg.host}:{cfg.opponents_port} sent nothing "
                f"valid for {silent:.2f} s"
            )

    # --------------------------------------------------------- management (track)
    def _fetch_track(self) -> Track:
        """The circuit from ``get_track_info`` (borders; the fast lane as reference path)."""
        try:
            info = msg.parse_track_info(self._management.request("get_track_info"))
        except msg.MessageError as exc:
            raise RigProtocolError(f"get_track_info: {exc}") from None
        name = self.static_info.track_full_name
        if info is None:
            raise RigProtocolError(
                f"get_track_info: the plugin found no track file for {name} "
                "(content/tracks/.../ai/fast_lane.ai); give the track as a file (--ac-track FILE)"
            )
        left, right = np.array(info.left_lane), np.array(info.right_lane)
        if left.shape != right.shape:
            raise RigProtocolError("get_track_info: left and right borders differ in length")
        centre = 0.5 * (left + right)
        half = 0.5 * np.hypot(*(left - right).T)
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

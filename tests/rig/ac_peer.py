"""A stand-in for the Assetto Corsa plugin on loopback, for the adapter's tests.

It follows shared/docs/assetto-corsa-protocol.md: an ego channel on UDP (``connect`` ->
``identified``, one JSON state per tick with a ``steps`` counter restarted at 0 on each
connect, JSON control replies applied as absolute inputs, ``disconnect``), the
opponents' stream on TCP (a count frame, then ``<length>HEADER-END<payload>`` frames),
and a management port on TCP (one command per connection: ``reset``,
``get_static_info``, ``get_track_info``, ``get_config``). Behind it runs the embedded
simulator, so the car obeys the controls it is sent.

Faults are injected on the ego channel's states: each datagram is dropped, duplicated,
held back and sent after the next one (reordered) or sent as is, drawn from a seeded
generator, and logged so that a test can compare the adapter's counters with what the
peer did. ``silent`` stops every answer; ``inject`` sends raw bytes on a channel.
"""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np

from hcsf.rig.ac_messages import FRAME_MARK, MessageError, frame, parse_controls
from hcsf.sim.controls import NEUTRAL, increment_from_absolute
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.observation import index
from hcsf.sim.track import Track

G = 9.80665


@dataclass
class Faults:
    """Shares of state datagrams dropped, duplicated and held back (exclusive per datagram)."""

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    seed: int = 0


@dataclass
class FaultLog:
    """What the peer did to its state datagrams."""

    sent: int = 0  # states produced (ticks while a client was connected)
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0


class AcPeer:
    """The embedded simulator behind the plugin's three sockets (ephemeral loopback ports).

    Parameters
    ----------
    track : the circuit.
    seed : seed of the simulator.
    n_opponents : opponents in the race (each is in every opponents frame).
    faults : fault injection on the state datagrams.
    hz : plugin ticks per second of wall time (the simulated time step stays 1/30 s);
        ``None``: no clock, the test calls ``tick`` (and a ``connect`` is answered with
        ``identified`` and one tick, standing for the plugin's next tick).
    """

    def __init__(
        self,
        track: Track,
        *,
        seed: int = 0,
        n_opponents: int = 1,
        faults: Faults | None = None,
        hz: float | None = 120.0,
    ) -> None:
        config = CoreConfig(n_opponents=n_opponents, max_episode_steps=None)
        self.core = BatchedRaceCore(track, 1, config, seed=seed)
        self.core.step(np.zeros((1, 3)))  # compile (or load) the kernels before serving
        self.core.reset(seed=seed)
        self.track = track
        self.faults = faults or Faults()
        self.log = FaultLog()
        self.hz = hz
        self.silent = False
        self.opponents_silent = False
        self.steps = 0
        self.last_info: dict[str, np.ndarray] = {}
        self.client: tuple[str, int] | None = None
        self.connects = 0
        self.resets = 0
        self.controls = NEUTRAL.copy()
        self.controls_received = 0
        self.controls_rejected = 0
        self.last_server_steps: int | None = None
        self.commands: list[str] = []
        self.last_obs: np.ndarray | None = None
        self.answers: dict[str, bytes] = {}  # management answers to send instead
        self._rng = np.random.default_rng(self.faults.seed)
        self._held: bytes | None = None
        self._force_send = False
        self._inject_ego: list[bytes] = []
        self._inject_opp: list[bytes] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind(("127.0.0.1", 0))
        self.udp.settimeout(0.02)
        self.opp_server = self._listen()
        self.mgmt_server = self._listen()
        self._opp_conn: socket.socket | None = None
        self.opp_connects = 0
        self._threads = [
            threading.Thread(target=self._ego_loop, daemon=True),
            threading.Thread(target=self._opp_accept_loop, daemon=True),
            threading.Thread(target=self._mgmt_loop, daemon=True),
        ]
        if hz is not None:
            self._threads.append(threading.Thread(target=self._tick_loop, daemon=True))
        for t in self._threads:
            t.start()

    @staticmethod
    def _listen() -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", 0))
        s.listen(4)
        s.settimeout(0.02)
        return s

    @property
    def ports(self) -> dict[str, int]:
        """The ports to give ``AcConfig``."""
        return {
            "ego_port": self.udp.getsockname()[1],
            "opponents_port": self.opp_server.getsockname()[1],
            "management_port": self.mgmt_server.getsockname()[1],
        }

    def inject(self, data: bytes, channel: str = "ego") -> None:
        """Send raw bytes on the next tick before the state (``ego``) or the frame (``opponents``)."""
        with self._lock:
            (self._inject_ego if channel == "ego" else self._inject_opp).append(data)

    def set_silent(self, silent: bool) -> None:
        """Stop (or resume) every answer, between two ticks."""
        with self._lock:
            self.silent = silent

    def send_disconnect(self) -> None:
        """The plugin ends the run: ``disconnect`` to the client."""
        with self._lock:
            if self.client is not None:
                self._send(b"disconnect")
                self.client = None

    def close(self) -> None:
        """Stop every thread and close the sockets."""
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        for s in (self.udp, self.opp_server, self.mgmt_server, self._opp_conn):
            if s is not None:
                s.close()

    # ------------------------------------------------------------ ego channel
    def _ego_loop(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.udp.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError:
                continue
            with self._lock:
                if self.silent:
                    continue
                self._handle_client(data, addr)

    def _handle_client(self, data: bytes, addr: tuple[str, int]) -> None:
        text = data.decode("utf-8", "replace")
        if text == "connect":
            self.client = addr
            self.steps = 0  # the plugin restarts its counter for every client
            self.connects += 1
            self._held = None
            self._send(b"identified")
            if self.hz is None:
                self.tick()
        elif text == "disconnect":
            if addr == self.client:
                self.client = None
        elif addr == self.client:
            try:
                controls = parse_controls(text)
            except MessageError:
                self.controls_rejected += 1
                return
            self.controls_received += 1
            self.controls = np.array([controls.steer, controls.acc, controls.brake])
            self.last_server_steps = controls.server_steps

    def _send(self, data: bytes) -> None:
        if self.client is None:
            return
        with contextlib.suppress(OSError):
            self.udp.sendto(data, self.client)

    # ------------------------------------------------------------------ ticks
    def _tick_loop(self) -> None:
        assert self.hz is not None
        period = 1.0 / self.hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += period
            with self._lock:
                self.tick()
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.monotonic()

    def manual_tick(self) -> None:
        """One tick from the test's thread (the peer made with ``hz=None``)."""
        with self._lock:
            self.tick()

    def wait_controls(self, count: int, timeout: float = 1.0) -> bool:
        """Wait (polling every ms) until ``count`` control replies have arrived."""
        deadline = time.monotonic() + timeout
        while self.controls_received < count and time.monotonic() < deadline:
            time.sleep(0.001)
        return self.controls_received >= count

    def tick(self) -> None:
        """One plugin tick: apply the controls, step the car, send the opponents and the state."""
        core = self.core
        action = increment_from_absolute(self.controls, core.controls[0])
        obs, _, _, _, info = core.step(action[None, :])
        self.last_obs, self.last_info = obs[0].copy(), info
        if self.silent or self.client is None:
            return
        self._send_opponents()
        for raw in self._inject_ego:
            self._send(raw)
        self._inject_ego.clear()
        self.steps += 1
        self._send_state(json.dumps(self.state_message(obs[0], info)).encode())

    def _send_state(self, data: bytes) -> None:
        """Send one state through the fault layer."""
        f, log = self.faults, self.log
        log.sent += 1
        if self._held is not None:  # the one after a held state always goes, then the held
            self._send(data)
            self._send(self._held)
            self._held = None
            return
        draw = self._rng.random()
        if draw < f.loss:
            log.dropped += 1
        elif draw < f.loss + f.duplicate:
            log.duplicated += 1
            self._send(data)
            self._send(data)
        elif draw < f.loss + f.duplicate + f.reorder:
            log.reordered += 1
            self._held = data
        else:
            self._send(data)

    def state_message(self, obs: np.ndarray, info: dict[str, np.ndarray]) -> dict[str, object]:
        """The documented state fields of the car after a step (AC's units)."""
        st = self.core.state
        yaw, vx, vy = float(st.yaw[0]), float(st.vx[0]), float(st.vy[0])
        c, s = np.cos(yaw), np.sin(yaw)
        slips = np.degrees(obs[index("slip_angle_fl") : index("slip_angle_rr") + 1] * 0.2)
        controls = self.core.controls[0]
        last = float(info["last_lap_time"][0])
        return {
            "steps": self.steps,
            "currentTime": float(info["time"][0]),
            "world_position_x": float(st.x[0]),
            "world_position_y": float(st.y[0]),
            "world_position_z": 0.0,
            "speed": float(np.hypot(vx, vy)),
            "velocity_x": c * vx - s * vy,
            "velocity_y": s * vx + c * vy,
            "velocity_z": 0.0,
            "local_velocity_x": vy,
            "local_velocity_y": 0.0,
            "local_velocity_z": vx,
            "angular_velocity_x": 0.0,
            "angular_velocity_y": 0.0,
            "angular_velocity_z": float(st.r[0]),
            "accelX": float(st.ax[0]) / G,
            "accelY": float(st.ay[0]) / G,
            "yaw": yaw,
            "pitch": 0.0,
            "roll": 0.0,
            "accStatus": 0.5 * (controls[1] + 1.0),
            "brakeStatus": 0.5 * (controls[2] + 1.0),
            "steerAngle": float(controls[0]) * 320.0,
            "actualGear": int(st.gear[0]) + 1,
            "RPM": float(st.rpm[0]),
            "LastFF": float(st.fy_front[0]),
            "NormalizedSplinePosition": float(info["nsp"][0]),
            "LapCount": int(info["lap"][0]),
            "BestLap": 0,
            "iLastTime": 0 if np.isnan(last) else int(last * 1000),
            "numberOfTyresOut": round(float(obs[index("out_of_track")]) * 4),
            "LapInvalidated": 0,
            "SlipAngle_fl": float(slips[0]),
            "SlipAngle_fr": float(slips[1]),
            "SlipAngle_rl": float(slips[2]),
            "SlipAngle_rr": float(slips[3]),
        }

    # -------------------------------------------------------------- opponents
    def _opp_accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.opp_server.accept()
            except (TimeoutError, OSError):
                continue
            with self._lock:
                if self._opp_conn is not None:
                    self._opp_conn.close()
                self._opp_conn = conn
                self.opp_connects += 1
                self._opp_send(frame(str(self.core.m).encode()))

    def _send_opponents(self) -> None:
        if self.opponents_silent:
            return
        core, st = self.core, self.core.state
        payload = [
            {
                "id": j,
                "world_position": [float(st.x[r]), float(st.y[r]), 0.0],
                "speedKMH": float(np.hypot(st.vx[r], st.vy[r])) * 3.6,
                "yaw": float(st.yaw[r]),
            }
            for j, r in enumerate(range(core.n, core.k))
        ]
        for raw in self._inject_opp:
            self._opp_send(raw)
        self._inject_opp.clear()
        self._opp_send(frame(json.dumps(payload).encode()))

    def _opp_send(self, data: bytes) -> None:
        if self._opp_conn is None:
            return
        try:
            self._opp_conn.sendall(data)
        except OSError:
            self._opp_conn.close()
            self._opp_conn = None

    # ------------------------------------------------------------- management
    def _mgmt_loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.mgmt_server.accept()
            except (TimeoutError, OSError):
                continue
            with conn:
                conn.settimeout(1.0)
                try:
                    command = conn.recv(1024).decode("utf-8", "replace")
                except OSError:
                    continue
                with self._lock:
                    if self.silent:
                        continue
                    self.commands.append(command)
                    answer = self._answer(command)
                if answer:
                    with contextlib.suppress(OSError):
                        conn.sendall(answer)

    def _answer(self, command: str) -> bytes:
        if command in self.answers:
            return self.answers[command]
        if command == "reset":
            self.resets += 1
            self.core.reset_envs([0])
            self.controls = NEUTRAL.copy()
            return b""
        if command == "get_static_info":
            return json.dumps(
                {
                    "TrackName": self.track.name,
                    "TrackConfiguration": "",
                    "TrackLength": self.track.length,
                    "CarName": "bmw_z4_gt3",
                    "MaxRpm": 7800,
                }
            ).encode()
        if command == "get_track_info":
            return json.dumps(self.track_info()).encode()
        if command == "get_config":
            return json.dumps({"ego_sampling_freq": self.hz}).encode()
        return b""

    def track_info(self) -> dict[str, list[list[float]]]:
        """Borders and fast lane of the track, every ~2 m, as ``get_track_info`` answers."""
        track, line = self.track, self.core.line
        s = np.arange(0.0, track.length, 2.0)
        wl, wr = track.widths_at(s)
        left = np.column_stack(track.to_xy(s, wl))
        right = np.column_stack(track.to_xy(s, -wr))
        fast = np.column_stack(track.to_xy(s, line.offset_at(s)))
        return {
            "left_lane": left.tolist(),
            "right_lane": right.tolist(),
            "fast_lane": fast.tolist(),
        }


__all__ = ["FRAME_MARK", "AcPeer", "FaultLog", "Faults"]

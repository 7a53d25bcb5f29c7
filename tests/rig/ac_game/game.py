"""A stand-in Assetto Corsa for the upstream plugin, run unmodified in this process.

``python game.py SPEC.json`` plays the game's part for ``plugin/sensors_par`` of
assetto_corsa_gym (the folder given in the spec): it installs the stand-ins (``ac``,
``acsys``, the named shared memory of ``named_memory.py``), lays out the folders the plugin
checks beside ``sys.executable``, applies the spec's config lines to the plugin's
``config`` (as a lab edits ``config.py``), calls ``acMain`` and then ``acUpdate`` at the
game's frame rate, drift-free, as AC does. The ego car follows known kinematics so that a
test can check each field the plugin sends: a circle of signed radius (+ = left) at constant
speed with a constant sideslip, or a straight line with constant acceleration; or, for a
long session, a closed path (the circuit's centre line) driven at constant speed; or a car
the plugin's applied controls drive (``driven``: ``DrivenCar``).

Frames of the stand-in (the plugin's own reading, ``structures.py``): the track plane is
(X, Y) = (AC z, AC x), AC's y is up. The car's plane pose is (x, y, yaw), yaw from +X toward
+Y, the opponents' convention of the plugin (``atan2`` of AC's x and z velocity). So AC's
``WorldPosition`` is [y, height, x], world ``Velocity`` [v_Y, 0, v_X], ``LocalVelocity``
[lateral (+ toward +90 degrees of yaw), 0, forward], ``LocalAngularVelocity`` [0, yaw rate,
0], ``AccG`` [lateral, 0, forward] in g, and the shared memory's ``heading`` is -yaw (the
plugin sends ``yaw = -heading``).

Controls (``vjoy_executed_by_server``): the plugin's ``vjoy_linux`` writes each control to
the event device of ``event_device.py``; every report (one control applied) is a line of
``controls.jsonl`` in the game's root: the frame, and steer, throttle, brake in [-1, 1] as
the plugin's client sends them (the raw axis / 32767). The stand-in assumes what the
plugin's ``vjoy_linux.setJoy`` says of the game: the X axis above its centre steers right,
so the client's steer +1 is full lock right (the platform's +1 is full lock left).

It prints ``READY`` once the plugin's sockets are open, and ``frames N`` every second.
"""

from __future__ import annotations

import bisect
import json
import math
import os
import socket
import struct
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
G = 9.80665


class ReusingSocket(socket.socket):
    """Windows lets a killed plugin's TCP ports be bound again at once; Linux needs SO_REUSEADDR."""

    def bind(self, address: object) -> None:
        if self.type == socket.SOCK_STREAM:
            self.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        super().bind(address)


class Car:
    """One car with known kinematics (plane frame of the module docstring)."""

    def __init__(self, spec: dict) -> None:
        self.x0, self.y0 = float(spec.get("x", 0.0)), float(spec.get("y", 0.0))
        self.yaw0 = float(spec.get("yaw", 0.0))
        self.v0 = float(spec.get("speed", 0.0))
        self.radius = spec.get("radius")  # signed, + = left; None: straight
        self.beta = float(spec.get("beta", 0.0))  # sideslip (rad), + = moving toward the left
        self.accel = float(spec.get("accel", 0.0))  # m/s^2 along the path (straight only)
        self.nan_every = int(spec.get("nan_every", 0))  # every n-th frame's position is NaN
        self.path = [tuple(p) for p in spec.get("path", [])]  # a closed line driven at speed
        self.t = 0.0
        self.frame = 0
        if self.path:
            self._arc = [0.0]
            for a, b in zip(self.path, self.path[1:] + self.path[:1], strict=True):
                self._arc.append(self._arc[-1] + math.dist(a, b))

    def at(self, t: float, frame: int) -> None:
        self.t, self.frame = t, frame

    def _on_path(self, t: float) -> tuple[float, float, float]:
        """(x, y, heading) ``v0 t`` along the closed path."""
        s = (self.v0 * t) % self._arc[-1]
        i = min(bisect.bisect_right(self._arc, s) - 1, len(self.path) - 1)
        (ax, ay), (bx, by) = self.path[i], self.path[(i + 1) % len(self.path)]
        u = (s - self._arc[i]) / max(self._arc[i + 1] - self._arc[i], 1e-9)
        return ax + u * (bx - ax), ay + u * (by - ay), math.atan2(by - ay, bx - ax)

    @property
    def rate(self) -> float:
        if self.path:  # the heading's change over the next tenth of a second
            a, b = self._on_path(self.t)[2], self._on_path(self.t + 0.1)[2]
            return ((b - a + math.pi) % (2 * math.pi) - math.pi) / 0.1
        return 0.0 if self.radius is None else self.v0 / float(self.radius)

    @property
    def speed(self) -> float:
        return self.v0 if self.radius is not None else self.v0 + self.accel * self.t

    @property
    def yaw(self) -> float:
        if self.path:
            return self._on_path(self.t)[2]
        return self.yaw0 + self.rate * self.t

    def position(self) -> tuple[float, float]:
        t, course0 = self.t, self.yaw0 + self.beta
        if self.nan_every and self.frame % self.nan_every == 0:
            return math.nan, math.nan
        if self.path:
            return self._on_path(t)[:2]
        if self.radius is None:
            s = self.v0 * t + 0.5 * self.accel * t * t
            return self.x0 + s * math.cos(course0), self.y0 + s * math.sin(course0)
        r, v = self.rate, self.v0
        course = course0 + r * t
        return (
            self.x0 + v / r * (math.sin(course) - math.sin(course0)),
            self.y0 - v / r * (math.cos(course) - math.cos(course0)),
        )

    def body_accel(self) -> tuple[float, float]:
        """(forward, lateral) acceleration in m/s^2 (lateral + toward the left)."""
        along = self.accel if self.radius is None and not self.path else 0.0
        normal = self.speed * self.rate
        b = self.beta
        return along * math.cos(b) - normal * math.sin(b), along * math.sin(b) + normal * math.cos(
            b
        )

    def world_velocity(self) -> tuple[float, float]:
        course = self.yaw + self.beta
        return self.speed * math.cos(course), self.speed * math.sin(course)


class DrivenCar(Car):
    """A car the plugin's applied controls drive (spec ``driven``): a kinematic bicycle.

    Throttle and brake (the client's [-1, 1], -1 released) accelerate and brake it; the client's
    steer turns its front wheels, + to the right (what ``vjoy_linux.setJoy`` says of the game),
    or to the left with ``steer_sign`` -1 (a game bound the other way, for the sign checks).
    """

    WHEELBASE, MAX_STEER, ACCEL, BRAKE = 2.7, 0.3, 4.0, 9.0

    def __init__(self, spec: dict) -> None:
        super().__init__(spec)
        self.steer_sign = float(spec.get("steer_sign", 1.0))
        self.controls = (0.0, -1.0, -1.0)  # the client's steer, acc, brake as last applied
        self.v, self.heading, self.px, self.py = self.v0, self.yaw0, self.x0, self.y0
        self.dv = 0.0

    def at(self, t: float, frame: int) -> None:
        dt = t - self.t
        _, acc, brake = self.controls
        self.dv = self.ACCEL * (acc + 1) / 2 - self.BRAKE * (brake + 1) / 2
        self.v = max(self.v + self.dv * dt, 0.0)
        self.dv = self.dv if self.v > 0 else 0.0
        self.heading += self.rate * dt
        self.px += self.v * math.cos(self.heading) * dt
        self.py += self.v * math.sin(self.heading) * dt
        super().at(t, frame)

    @property
    def rate(self) -> float:
        delta = -self.steer_sign * self.controls[0] * self.MAX_STEER  # + = left
        return self.v * math.tan(delta) / self.WHEELBASE

    @property
    def speed(self) -> float:
        return self.v

    @property
    def yaw(self) -> float:
        return self.heading

    def position(self) -> tuple[float, float]:
        return self.px, self.py

    def body_accel(self) -> tuple[float, float]:
        return self.dv, self.v * self.rate


class Game:
    """What ``ac`` and the shared memory answer: the ego car, opponents, the track."""

    def __init__(self, spec: dict) -> None:
        self.spec = spec
        self.track_name = spec.get("track_name", "hcsf_ring")
        self.track_config = spec.get("track_config", -1)
        self.track_length = float(spec.get("track_length", 1000.0))
        self.car_name = spec.get("car_name", "ks_standin_gt3")
        ego = spec.get("ego", {})
        self.ego = DrivenCar(ego) if ego.get("driven") else Car(ego)
        self.opponents = [Car(o) for o in spec.get("opponents", [])]
        self.slow_s = float(spec.get("slow_management_s", 0.0))
        self.resets = 0
        self.info = None
        self.frame = 0
        self.applied = 0
        self._controls_log = None

    def log_controls_to(self, path: Path) -> None:
        """Append each applied control to ``path`` (one JSON line each, flushed)."""
        self._controls_log = open(path, "a", buffering=1)  # noqa: SIM115 (lives with the game)

    def on_control(self, steer: int, throttle: int, brake: int) -> None:
        """One control the plugin's vJoy applied: logged with the frame it came in."""
        self.applied += 1
        if isinstance(self.ego, DrivenCar):
            self.ego.controls = (steer / 32767, throttle / 32767, brake / 32767)
        if self._controls_log is not None:
            line = {"frame": self.frame, "steer": steer / 32767, "throttle": throttle / 32767}
            line["brake"] = brake / 32767
            self._controls_log.write(json.dumps(line) + "\n")

    def slow(self, value: object) -> object:
        """A management answer delayed by ``slow_management_s`` (the plugin's own threads only)."""
        if self.slow_s and threading.current_thread() is not threading.main_thread():
            time.sleep(self.slow_s)
        return value

    def reset_car(self) -> None:
        self.resets += 1
        sys.stdout.write("stand-in: car reset\n")

    def car(self, car_id: int) -> Car:
        return self.ego if car_id == 0 else self.opponents[car_id - 1]

    def car_state(self, car_id: int, channel: str, wheel: int | None) -> object:
        car = self.car(car_id)
        x, y = car.position()
        vx_world, vy_world = car.world_velocity()
        v = car.speed
        if channel == "WorldPosition":
            return [y, 0.0, x]
        if channel == "Velocity":
            return [vy_world, 0.0, vx_world]
        if channel == "LocalVelocity":
            return [v * math.sin(car.beta), 0.0, v * math.cos(car.beta)]
        if channel == "LocalAngularVelocity":
            return [0.0, car.rate, 0.0]
        if channel == "AccG":
            forward, lateral = car.body_accel()
            return [lateral / G, 0.0, forward / G]
        if channel == "SpeedMS":
            return v
        if channel == "SpeedKMH":
            return 3.6 * v
        if channel == "NormalizedSplinePosition":
            distance = v * car.t
            return (float(self.spec.get("start_nsp", 0.0)) + distance / self.track_length) % 1.0
        if channel == "TyreContactPoint":
            half_track, half_base = 0.8, 1.3
            side = -half_track if wheel in (0, 2) else half_track
            ahead = half_base if wheel in (0, 1) else -half_base
            return [x + side, 0.0, y + ahead]
        scalars = {
            "Gas": 0.5, "Brake": 0.0, "Gear": 3, "RPM": 5000.0, "Steer": 45.0,
            "LastFF": 0.3, "LapInvalidated": 0, "LapCount": 0, "BestLap": 0,
            "CGHeight": 0.4, "TyreRadius": 0.33, "Clutch": 1.0,
        }  # fmt: skip
        if channel in scalars:
            return scalars[channel]
        if channel == "SlipAngle":
            return [1.0, 2.0, 3.0, 4.0]
        return [0.0, 0.0, 0.0, 0.0]  # per-wheel channels the tests do not read

    def write_shared_memory(self, frame: int) -> None:
        """The structures ``sim_info`` maps: what the plugin reads of them."""
        info = self.info
        info.physics.packetId = frame
        info.graphics.packetId = frame
        info.physics.heading = -self.ego.yaw
        info.physics.pitch = 0.01
        info.physics.roll = -0.02
        info.physics.numberOfTyresOut = int(self.spec.get("tyres_out", 0))
        info.graphics.iCurrentTime = int(1000 * self.ego.t)
        info.graphics.iLastTime = 0
        info.graphics.completedLaps = 0


def write_fast_lane(folder: Path, points: list[list[float]], half_width: float) -> None:
    """``ai/fast_lane.ai`` as the plugin reads it, from plane points (X, Y) of the centre line.

    AC's ideal points are (x, y, z, dist, id) with AC x = plane Y and z = plane X; the
    detail rows' 7th and 8th floats are the distances to the right and left borders.
    """
    (folder / "ai").mkdir(parents=True, exist_ok=True)
    n = len(points)
    with open(folder / "ai" / "fast_lane.ai", "wb") as out:
        out.write(struct.pack("4i", 7, n, 0, 0))
        dist = 0.0
        for i, (px, py) in enumerate(points):
            if i:
                dist += math.dist(points[i - 1], (px, py))
            out.write(struct.pack("4f i", py, 0.0, px, dist, i))
        for _ in range(n):
            row = [0.0] * 18
            row[1], row[2], row[3], row[6], row[7] = 30.0, 1.0, 0.0, half_width, half_width
            out.write(struct.pack("18f", *row))


def install(spec: dict, root: Path) -> None:
    """The stand-ins on ``sys.path`` and in ``sys.modules``, the game's folders, the cwd."""
    import named_memory  # after HERE is on sys.path

    sys.modules["mmap"] = named_memory
    socket.socket = ReusingSocket  # type: ignore[misc]
    for sub in ("system\\x64\\DLLs", "system\\x64\\Lib"):  # what sensors_par checks, Windows-style
        (root / sub).mkdir(parents=True, exist_ok=True)
    sys.executable = str(root / "acs.exe")
    sys.path.insert(1, spec["plugin_dir"])
    os.chdir(root)
    if spec.get("fast_lane"):
        config = spec.get("track_config", -1)
        folder = root / "content" / "tracks" / spec.get("track_name", "hcsf_ring")
        if config != -1:
            folder = folder / str(config)
        write_fast_lane(folder, spec["fast_lane"], float(spec.get("half_width", 6.0)))


def main(spec_path: str) -> None:
    spec = json.loads(Path(spec_path).read_text())
    root = Path(spec["root"])
    sys.path.insert(0, str(HERE))
    install(spec, root)
    import ac

    game = Game(spec)
    ac.GAME = game
    import event_device

    event_device.install(game.on_control)
    game.log_controls_to(root / "controls.jsonl")
    import config as plugin_config  # the plugin's own config.py

    for name, value in spec.get("config", {}).items():  # the lab's config lines
        setattr(plugin_config.config, name, value)
    import sim_info  # the plugin's own, over the named memory

    game.info = sim_info.info
    import sensors_par

    fps = float(spec.get("fps", plugin_config.config.sampling_freq))
    game.ego.at(0.0, 0)
    game.write_shared_memory(0)
    sensors_par.acMain(1)
    sys.stdout.write("READY\n")
    sys.stdout.flush()
    t0, frame = time.monotonic(), 0
    while True:
        frame += 1
        due = t0 + frame / fps
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        t = frame / fps
        game.frame = frame
        for car in (game.ego, *game.opponents):
            car.at(t, frame)
        game.write_shared_memory(frame)
        sensors_par.acUpdate(1.0 / fps)
        if frame % round(fps) == 0:
            sys.stdout.write(f"frames {frame}\n")
            sys.stdout.flush()


if __name__ == "__main__":
    main(sys.argv[1])

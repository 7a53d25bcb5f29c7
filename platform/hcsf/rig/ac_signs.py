"""Check, in the real game, the signs the adapter and its test stand-in assume of Assetto Corsa.

``python -m hcsf.rig.ac_signs [--ac-host HOST] [--ac-track FILE]`` (docs/rig.md, "Checking the stand-in's
signs"), with the car at rest on a straight part of the track and nobody else driving it:
the platform drives it through the plugin for about ten seconds (throttle straight ahead, a
gentle left turn, a gentle right turn, the brake), records every state and prints one line per
check, ``ok`` or ``FAIL`` with the figures, then exits 0 when every check passed. Each check is
one assumption written at the top of tests/rig/ac_game/game.py or in ``ac_messages``:

- ``steer``: the platform's steer +1 turns the car left (the client's steer is sent negated:
  vJoy's X axis above its centre steers right);
- ``heading``: the yaw rate is the rate of the yaw the plugin sends (yaw = -heading);
- ``forward``: ``local_velocity_x`` is the forward speed, and the car moves along its yaw;
- ``lateral accel``: ``accelX`` is + toward the left (AccG is the car's acceleration);
- ``longitudinal accel``: ``accelY`` is + forward.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

import numpy as np

from hcsf.rig.assetto import AcConfig, AssettoCorsaRig
from hcsf.sim.controls import increment_from_absolute
from hcsf.sim.observation import index, physical
from hcsf.sim.track import Track
from hcsf.sim.track_io import load_track

#: The manoeuvre: (seconds, absolute [steer, throttle, brake]) held in turn.
MANOEUVRE = (
    ("straight", 3.0, (0.0, 0.4, -1.0)),
    ("left", 2.5, (0.3, 0.0, -1.0)),
    ("right", 2.5, (-0.3, 0.0, -1.0)),
    ("brake", 2.0, (0.0, -1.0, 0.6)),
)


@dataclass(frozen=True)
class Check:
    """One assumption and whether the recorded states bear it out."""

    name: str
    ok: bool
    detail: str

    def line(self) -> str:
        return f"{'ok  ' if self.ok else 'FAIL'} {self.name}: {self.detail}"


def drive(rig: AssettoCorsaRig) -> dict[str, np.ndarray]:
    """Drive the manoeuvre; per state: phase, time, x, y, yaw and the read fields."""
    rows: list[tuple] = []
    state = rig.observe()
    for phase, seconds, target in MANOEUVRE:
        for _ in range(round(seconds * rig.control_hz)):
            rig.apply(increment_from_absolute(np.array(target), state.controls, rig.control_hz))
            state = rig.observe()
            f, v = rig._frame, physical(state.obs)
            rows.append((phase, state.time, f.x, f.y, f.yaw, state.speed,
                         v[index("velocity_long")], v[index("yaw_rate")],
                         v[index("accel_long")], v[index("accel_lat")]))  # fmt: skip
    names = ("phase", "t", "x", "y", "yaw", "speed", "v_long", "yaw_rate", "a_long", "a_lat")
    return {n: np.array([r[i] for r in rows]) for i, n in enumerate(names)}


def checks(rec: dict[str, np.ndarray]) -> list[Check]:
    """The sign checks of a recorded manoeuvre (``drive``)."""
    phase = rec["phase"]
    moving = rec["speed"] > 2.0
    left, right = (phase == "left") & moving, (phase == "right") & moving
    straight = (phase == "straight") & moving
    out = []
    r_left, r_right = _mean(rec["yaw_rate"], left), _mean(rec["yaw_rate"], right)
    out.append(Check("steer", r_left > 0 > r_right,
                     f"yaw rate {r_left:+.3f} rad/s steering left, {r_right:+.3f} right "
                     "(want + then -)"))  # fmt: skip
    dyaw = np.diff(np.unwrap(rec["yaw"])) / np.maximum(np.diff(rec["t"]), 1e-3)
    turning = (left | right)[1:]
    measured, read = _mean(dyaw, turning), _mean(rec["yaw_rate"][1:], turning)
    agree = np.sign(dyaw[turning]) == np.sign(rec["yaw_rate"][1:][turning])
    out.append(Check("heading", bool(turning.any()) and float(agree.mean()) > 0.9,
                     f"the yaw changes in the yaw rate's direction in {100 * agree.mean():.0f}% "
                     f"of turning states (mean d(yaw)/dt {measured:+.3f}, yaw rate {read:+.3f})"))  # fmt: skip
    step = np.hypot(np.diff(rec["x"]), np.diff(rec["y"])) / np.maximum(np.diff(rec["t"]), 1e-3)
    course = np.arctan2(np.diff(rec["y"]), np.diff(rec["x"]))
    off = np.abs((course - rec["yaw"][1:] + math.pi) % (2 * math.pi) - math.pi)
    s1 = straight[1:]
    v_read, v_moved = _mean(rec["v_long"][1:], s1), _mean(step, s1)
    out.append(Check("forward", v_read > 0 and abs(v_read - v_moved) < 0.2 * v_moved + 0.5
                     and _mean(off, s1) < 0.2,
                     f"local_velocity_x {v_read:.2f} m/s, moved {v_moved:.2f} m/s, course off "
                     f"the yaw by {_mean(off, s1):.3f} rad"))  # fmt: skip
    a_left, a_right = _mean(rec["a_lat"], left), _mean(rec["a_lat"], right)
    out.append(Check("lateral accel", a_left > 0 > a_right,
                     f"{a_left:+.2f} m/s^2 turning left, {a_right:+.2f} right (want + then -)"))  # fmt: skip
    accelerating = (phase == "straight") & (rec["speed"] > 0.5)
    braking = (phase == "brake") & moving
    a_on, a_off = _mean(rec["a_long"], accelerating), _mean(rec["a_long"], braking)
    out.append(Check("longitudinal accel", a_on > 0 > a_off,
                     f"{a_on:+.2f} m/s^2 on the throttle, {a_off:+.2f} braking (want + then -)"))  # fmt: skip
    return out


def _mean(values: np.ndarray, where: np.ndarray) -> float:
    return float(values[where].mean()) if where.any() else math.nan


def main(argv: list[str] | None = None) -> int:
    """Connect, drive the manoeuvre, print the checks; 0 when all passed."""
    parser = argparse.ArgumentParser(prog="python -m hcsf.rig.ac_signs", description=__doc__)
    parser.add_argument("--ac-host", default="127.0.0.1", help="the plugin's host")
    parser.add_argument("--ac-track", default=None, help="the track file (default: the plugin's)")
    args = parser.parse_args(argv)
    track = None if args.ac_track is None else load_track(args.ac_track)
    return run(AcConfig(host=args.ac_host), track)


def run(config: AcConfig, track: Track | None = None) -> int:
    """Drive the manoeuvre on the plugin at ``config``, print each check; 0 when all passed."""
    with AssettoCorsaRig(config, track=track) as rig:
        results = checks(drive(rig))
    for check in results:
        print(check.line())
    return 0 if all(c.ok for c in results) else 1


if __name__ == "__main__":
    sys.exit(main())

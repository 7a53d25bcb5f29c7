"""Synthetic novices whose errors build over seconds: the "people" driver family (issue 32).

`SyntheticDriver`'s failures are last-second steering slips. The paper's novices fail
otherwise (Fig. 2): they miss braking points and brake too little, carry too much speed into
a corner, run wide and over-correct. `PeopleDriver` is a `SyntheticDriver` that, at the start
of every braking zone, picks how it approaches that corner from its skill's mix (data:
hcsf/data/driver_mix.toml, validated by `load_driver_mix`):

- ``clean``: as `SyntheticDriver` drives it;
- ``late_brake``: the braking point read ``LATE_BRAKE_M`` metres later and the brake pedal
  pressed at most part-way (``BRAKE_PRESS``);
- ``hot_entry``: the speed aimed for raised by ``HOT_ENTRY_SPEED`` of the line's;
- ``understeer``: in the corner the wheel is turned less and less of the lock needed
  (``UNDERSTEER_RATE`` of it per second, at most ``UNDERSTEER_MAX``), a little faster than
  aimed (``UNDERSTEER_SPEED``): the car runs wide over seconds;
- ``overcorrect``: the same, then after ``OVERCORRECT_AFTER`` seconds of running wide the
  wheel is yanked to the inside (``YANK``) for ``OVERCORRECT_S`` seconds.

Every size is scaled by the skill's ``severity`` and by a per-corner draw in [0.6, 1.4]; an
error lasts at most ``EPISODE_S`` seconds. The steering wobble is scaled by the skill's
``slip_noise``; the mix may also set the family's ``aggressiveness`` (power with lock) and
``hand_rate`` (how fast the wheel turns) in place of the skill profile's. The family draws
from a stream of its own (seeded from ``seed``), two numbers per person every tick, so its
random numbers never depend on how any car drives, and `SyntheticDriver`'s own draws are
exactly those it makes alone.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

import numpy as np

from hcsf.sim.drivers import SyntheticDriver, novice_gains
from hcsf.sim.follower import CarView
from hcsf.sim.raceline import RacingLine
from hcsf.sim.track import Array

#: The ways a corner is approached, in the order of the mix's cumulative shares.
CORNER_KINDS = ("clean", "late_brake", "hot_entry", "understeer", "overcorrect")
CLEAN, LATE_BRAKE, HOT_ENTRY, UNDERSTEER, OVERCORRECT = range(5)
#: The skill levels a mix must cover (the paper's scale, study_protocol/skill_scale.toml).
MIX_SKILLS = (1, 2, 3, 4, 5)
MIX_FILE = "driver_mix.toml"

LATE_BRAKE_M = 50.0  # m: how much later the braking point is read
BRAKE_PRESS = (0.55, 0.3)  # brake pressed at most 0.55 - 0.3·size of its travel (too little)
HOT_ENTRY_SPEED = 0.35  # share above the aimed-for speed
UNDERSTEER_RATE = 0.5  # share of the needed lock lost per second in the corner (runs wide)
UNDERSTEER_MAX = 0.7  # the most of the lock lost
UNDERSTEER_SPEED = 0.08  # share above the aimed-for speed while running wide
OVERCORRECT_AFTER = 1.2  # s of running wide after which the over-correction starts
OVERCORRECT_S = 0.8  # s the over-correction lasts
YANK = 0.45  # normalised steer added toward the inside during the over-correction
EPISODE_S = 8.0  # s: the longest an error lasts after its braking zone begins
CORNER_CURVATURE = 1.0 / 250.0  # 1/m: where the line bends more than this, the car is cornering


class DriverMixError(ValueError):
    """A driver mix file that cannot be used: the message is one line naming the problem."""


@dataclass(frozen=True)
class PeopleMix:
    """How a person of one skill approaches corners (one table of driver_mix.toml)."""

    corners: tuple[float, ...]  # share of corners per CORNER_KINDS entry; sums to one
    slip_noise: float  # share of SyntheticDriver's steering wobble kept
    severity: float  # scale of every error's size
    aggressiveness: float | None = None  # replaces the skill profile's (power with lock)
    hand_rate: float | None = None  # replaces the skill profile's (normalised steer per s)

    def share(self, kind: str) -> float:
        """The share of corners approached as ``kind``."""
        return self.corners[CORNER_KINDS.index(kind)]


def _mix_of(skill: int, table: object, where: str) -> PeopleMix:
    """One skill's table as a `PeopleMix`, or DriverMixError naming what is wrong."""
    if not isinstance(table, Mapping):
        raise DriverMixError(f"{where}: skill {skill} is not a table")
    unknown = sorted(
        set(table) - {"corners", "slip_noise", "severity", "aggressiveness", "hand_rate"}
    )
    if unknown:
        raise DriverMixError(f"{where}: skill {skill} has unknown key(s) {unknown}")
    corners = table.get("corners")
    if not isinstance(corners, Mapping):
        raise DriverMixError(f"{where}: skill {skill} has no corners mix")
    odd = sorted(set(corners) - set(CORNER_KINDS))
    if odd:
        raise DriverMixError(
            f"{where}: skill {skill} names unknown corner kind(s) {odd}; known: {CORNER_KINDS}"
        )
    shares = tuple(corners.get(k, 0.0) for k in CORNER_KINDS)
    if not all(isinstance(v, int | float) and 0.0 <= v <= 1.0 for v in shares):
        raise DriverMixError(f"{where}: skill {skill}'s corner shares must be numbers in [0, 1]")
    total = math.fsum(shares)
    if abs(total - 1.0) > 1e-9:
        raise DriverMixError(f"{where}: skill {skill}'s corner mix sums to {total:g}, not 1")
    values = {}
    for key in ("slip_noise", "severity"):
        value = table.get(key, 1.0)
        if not isinstance(value, int | float) or not 0.0 <= value <= 5.0:
            raise DriverMixError(f"{where}: skill {skill}'s {key} must be a number in [0, 5]")
        values[key] = float(value)
    power = table.get("aggressiveness")
    if power is not None and not (isinstance(power, int | float) and 0.0 <= power <= 1.0):
        raise DriverMixError(f"{where}: skill {skill}'s aggressiveness must be a number in [0, 1]")
    hands = table.get("hand_rate")
    if hands is not None and not (isinstance(hands, int | float) and 0.5 <= hands <= 10.0):
        raise DriverMixError(f"{where}: skill {skill}'s hand_rate must be a number in [0.5, 10]")
    return PeopleMix(
        tuple(float(v) for v in shares),
        **values,
        aggressiveness=None if power is None else float(power),
        hand_rate=None if hands is None else float(hands),
    )


def parse_driver_mix(text: str, where: str = MIX_FILE) -> dict[int, PeopleMix]:
    """The mixes of a driver_mix.toml text by skill; DriverMixError (one line) when unusable."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DriverMixError(f"{where}: not valid TOML ({exc})") from None
    skills = data.get("skill")
    if not isinstance(skills, Mapping):
        raise DriverMixError(f"{where}: no [skill.N] tables")
    bad = sorted(k for k in skills if not (k.isdigit() and int(k) in MIX_SKILLS))
    if bad:
        raise DriverMixError(f"{where}: skill(s) {bad} are not levels {MIX_SKILLS}")
    missing = [k for k in MIX_SKILLS if str(k) not in skills]
    if missing:
        raise DriverMixError(f"{where}: skill {missing[0]} has no mix")
    return {k: _mix_of(k, skills[str(k)], where) for k in MIX_SKILLS}


def load_driver_mix(path: Path | str | None = None) -> dict[int, PeopleMix]:
    """The driver mix file (default: the packaged hcsf/data/driver_mix.toml), validated."""
    if path is None:
        text = resources.files("hcsf").joinpath("data", MIX_FILE).read_text(encoding="utf-8")
        return parse_driver_mix(text)
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DriverMixError(f"{path}: cannot be read ({exc.strerror})") from None
    return parse_driver_mix(text, str(path))


class PeopleDriver(SyntheticDriver):
    """A `SyntheticDriver` whose corners go wrong over seconds, by its skill's mix.

    Parameters are `SyntheticDriver`'s, plus ``mix``: the skill's `PeopleMix` (default: the
    packaged driver_mix.toml's). ``error_kind`` holds each car's current corner kind
    (`CORNER_KINDS` index; clean once the error is over) and ``corner_kind`` the kind drawn for
    the corner under way (kept after the error is over), for checks and benchmarks.
    """

    def __init__(
        self,
        line: RacingLine,
        skill: int,
        n_cars: int = 1,
        session: int = 0,
        seed: int | None = None,
        control_hz: float = 30.0,
        personas: Sequence[int] | None = None,
        mix: PeopleMix | None = None,
    ) -> None:
        self.mix = mix if mix is not None else load_driver_mix()[skill]
        self._cumulative = np.cumsum(self.mix.corners)[:-1]
        self.error_rng = np.random.default_rng(None if seed is None else [seed, 32])
        super().__init__(line, skill, n_cars, session, seed, control_hz, personas)
        self._noise_gain = self._noise_gain * self.mix.slip_noise
        if self.mix.aggressiveness is not None:
            self.profile = replace(self.profile, aggressiveness=self.mix.aggressiveness)
            self.gains = novice_gains(self.profile)
        if self.mix.hand_rate is not None:
            self.profile = replace(self.profile, hand_rate=self.mix.hand_rate)
            self._limit = self._limit.copy()
            self._limit[0] = self.mix.hand_rate * self.dt

    def reset(self, rows: Array | None = None) -> None:
        """Forget memory (and any error under way) of all cars, or of ``rows``."""
        super().reset(rows)
        if rows is None:
            self.error_kind = np.zeros(self.n, np.int64)
            self.corner_kind = np.zeros(self.n, np.int64)
            self.error_time = np.full(self.n, EPISODE_S)
            self.error_size = np.zeros(self.n)
            self.drift = np.zeros(self.n)
            self.inside = np.zeros(self.n)
            self.flip_time = np.zeros(self.n)
            self._was_braking = np.zeros(self.n, bool)
            return
        rows = np.asarray(rows)
        self.error_kind[rows] = CLEAN
        self.corner_kind[rows] = CLEAN
        self.error_time[rows] = EPISODE_S
        self.drift[rows] = 0.0
        self.flip_time[rows] = 0.0

    def _draw_corner(self, braking: Array) -> None:
        """At each new braking zone: this corner's kind and size (two draws per person)."""
        u = self.error_rng.random((2, self.n_personas))
        new = braking & ~self._was_braking
        self._was_braking = braking
        self.error_time += self.dt
        if new.any():
            kind = self._spread(np.searchsorted(self._cumulative, u[0], side="right"))
            self.error_kind[new] = self.corner_kind[new] = kind[new]
            self.error_size[new] = self._spread(0.6 + 0.8 * u[1])[new] * self.mix.severity
            self.error_time[new] = 0.0
            self.drift[new] = 0.0
        self.error_kind[self.error_time >= EPISODE_S] = CLEAN

    def _lock_loss(self, view: CarView) -> Array:
        """Share of the steering lock withheld (understeer, overcorrect), per car; starts the
        over-correction once an overcorrect corner has run wide long enough."""
        kappa = self.line.curvature[self.line.track.index_of(view.s)]
        cornering = np.abs(kappa) > CORNER_CURVATURE
        wide = (self.error_kind == UNDERSTEER) | (self.error_kind == OVERCORRECT)
        grow = wide & cornering
        self.inside = np.where(grow & (self.drift == 0.0), np.sign(kappa), self.inside)
        self.drift = np.where(grow, self.drift + self.dt, np.where(wide, self.drift, 0.0))
        flip = (self.error_kind == OVERCORRECT) & (self.drift >= OVERCORRECT_AFTER)
        self.flip_time = np.where(flip, OVERCORRECT_S, np.maximum(self.flip_time - self.dt, 0.0))
        self.error_kind = np.where(flip, CLEAN, self.error_kind)
        loss = np.minimum(UNDERSTEER_RATE * self.error_size * self.drift, UNDERSTEER_MAX)
        return np.where(grow & ~flip, loss, 0.0)

    def _follow(self, view: CarView, shift: Array, scale: Array, cap: Array, late: Array) -> Array:
        """The line follower's inputs with this corner's error added to the aims."""
        braking = self.in_brake
        self._draw_corner(braking)
        if not self.error_kind.any() and not self.flip_time.any():  # every car clean
            return super()._follow(view, shift, scale, cap, late)
        kind, size = self.error_kind.copy(), self.error_size
        loss = self._lock_loss(view)
        wide = (kind == UNDERSTEER) | (kind == OVERCORRECT)
        hot = np.where(kind == HOT_ENTRY, HOT_ENTRY_SPEED * size, 0.0)
        hot += np.where(wide, UNDERSTEER_SPEED * size, 0.0)
        late_braking = kind == LATE_BRAKE
        late = late + np.where(late_braking & braking, LATE_BRAKE_M * size, 0.0)
        target = super()._follow(view, shift, scale * (1.0 + hot), cap, late)
        pressed = np.maximum(BRAKE_PRESS[0] - BRAKE_PRESS[1] * size, 0.1)
        ceiling = 2.0 * pressed - 1.0
        target[:, 2] = np.where(late_braking, np.minimum(target[:, 2], ceiling), target[:, 2])
        yank = np.where(self.flip_time > 0.0, self.inside * YANK * size, 0.0)
        steer = target[:, 0] * (1.0 - loss) + yank
        target[:, 0] = np.minimum(np.maximum(steer, -1.0), 1.0)
        return target


#: The novice families a simulated study can draw its drivers from: today's slips, or people.
NOVICE_FAMILIES = ("synthetic", "people")


def make_novice(
    family: str,
    line: RacingLine,
    skill: int,
    mixes: Mapping[int, PeopleMix] | None = None,
    **kwargs: object,
) -> SyntheticDriver:
    """A novice of ``family`` (`NOVICE_FAMILIES`): ``synthetic`` is today's `SyntheticDriver`
    (the same draws, the same steps), ``people`` a `PeopleDriver` with its skill's mix from
    ``mixes`` (default: the packaged file's). ``kwargs`` go to the driver."""
    if family == "synthetic":
        return SyntheticDriver(line, skill, **kwargs)  # type: ignore[arg-type]
    if family == "people":
        mix = (mixes if mixes is not None else load_driver_mix())[skill]
        return PeopleDriver(line, skill, mix=mix, **kwargs)  # type: ignore[arg-type]
    raise ValueError(f"novice family must be one of {', '.join(NOVICE_FAMILIES)}, got {family!r}")

"""Drivers: a scripted expert, an overtaking policy and synthetic humans by skill level.

Every driver works on N cars at once and returns ABSOLUTE inputs (N, 3) of
[steer, throttle, brake] in [-1, 1], as a person's wheel and pedals would; turn
them into the environment's action increment with ``Driver.action`` (which uses
``controls.increment_from_absolute``, the one documented conversion).

Skill follows the paper's 5-level scale: 1 = no driving experience, 2 = driving
licence, 3 = regular driver with some games, 4 = experienced sim racer,
5 = real racing experience.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from hcsf.sim import kernels
from hcsf.sim.controls import increment_from_absolute
from hcsf.sim.follower import CarView, FollowerGains, follow
from hcsf.sim.raceline import BRAKE, RacingLine
from hcsf.sim.track import Array


class Driver:
    """Base class: ``act(view) -> (N, 3)`` absolute inputs."""

    def act(self, view: CarView) -> Array:  # pragma: no cover - interface
        """Absolute [steer, throttle, brake] in [-1, 1] for each car."""
        raise NotImplementedError

    def action(self, view: CarView, controls: Array) -> Array:
        """The environment action (increment) that moves ``controls`` toward ``act(view)``."""
        return increment_from_absolute(self.act(view), controls)

    def reset(self, rows: Array | None = None) -> None:
        """Forget per-car memory (after an environment reset); no-op by default."""


def follow_speed(lead_speed: Array, room: Array, decel: float) -> Array:
    """Speed that closes ``room`` metres behind a car at ``lead_speed`` braking at ``decel``.

    With negative room (too close) it is below the lead car's speed, to drop back.
    """
    ahead = np.sqrt(lead_speed**2 + 2.0 * decel * np.maximum(room, 0.0))
    return np.where(room > 0.0, ahead, np.maximum(lead_speed + 0.5 * room, 0.0))


def off_line_speed(shift: Array) -> Array:
    """Share of the line's speed that is safe ``shift`` metres off the racing line."""
    return _clip(1.0 - 0.04 * np.abs(shift), 0.75, 1.0)


def _clip(a: Array, lo: Array | float, hi: Array | float) -> Array:
    """``np.clip`` by its definition, min(max(a, lo), hi), the same values (NaN kept) for a
    fraction of its cost on the one- and three-element arrays of a driver's tick."""
    return np.minimum(np.maximum(a, lo), hi)


#: Where a pass looks for a straight road: these distances ahead (m), as a (1, 3) row.
_PASS_LOOKAHEAD_M = np.array([0.0, 30.0, 60.0])[None, :]

#: Follower tuning of the scripted policies: a short speed preview tracks the profile closely.
EXPERT_GAINS = FollowerGains(speed_preview=0.1)


class ExpertDriver(Driver):
    """A fast, clean performance policy: tracks the racing line at the profile speed.

    It ignores opponents (the paper's nominal warmup policy).
    """

    def __init__(self, line: RacingLine, speed_scale: float = 1.0) -> None:
        self.line = line
        self.speed_scale = speed_scale

    def act(self, view: CarView) -> Array:
        return follow(self.line, view, 0.0, self.speed_scale, None, EXPERT_GAINS)


class OvertakingDriver(Driver):
    """Like the expert, but passes a slower car ahead on the side with more room.

    Within ``engage`` metres behind an opponent it moves to a passing lane
    ``pass_offset`` metres beside the opponent; where the track has no room for
    that it follows at a gap instead. Collision avoidance is not guaranteed (as
    for the paper's overtaking policy).
    """

    def __init__(
        self,
        line: RacingLine,
        engage: float = 60.0,
        pass_offset: float = 4.2,
        follow_gap: float = 10.0,
        shift_rate: float = 2.5,
    ) -> None:
        self.line = line
        self.shift_rate = shift_rate
        self._shift: Array | None = None
        self.engage = engage
        self.pass_offset = pass_offset
        self.follow_gap = follow_gap

    def passing_offset(self, view: CarView) -> tuple[Array, Array]:
        """Lateral shift of the line for a pass, and a speed cap while a pass does not fit.

        Near an opponent (12 m behind it to ``engage`` m ahead) where the road is straight for
        60 m (curvature under 1/250 m), or already alongside and 2.6 m apart (finishing a pass),
        the car moves to a lane ``pass_offset`` m beside the opponent: on the side it is already
        on (more than 1 m off), otherwise the roomier one, if the lane fits inside the edges
        less the line's margin and 0.8 m. Behind an opponent in its lane (within 150 m, under
        2.6 m apart) the speed is capped to keep ``follow_gap`` plus a 0.8 s headway
        (``follow_speed`` at 5 m/s²). The loop over cars is ``kernels.passing_offsets``.
        """
        track = self.line.track
        k = view.s.shape[0]
        shift, cap = np.empty(k), np.empty(k)
        kernels.passing_offsets(
            view.s, view.n, view.speed, view.opp_ds, view.opp_n, view.opp_speed,
            track.curvature, self.line.offset, track.wl, track.wr, 1.0 / track.ds,
            _PASS_LOOKAHEAD_M[0], self.line.edge_margin + 0.8, float(self.engage),
            float(self.pass_offset), float(self.follow_gap), shift, cap,
        )  # fmt: skip
        return shift, cap

    def act(self, view: CarView) -> Array:
        shift, cap = self.smoothed_pass(view)
        return follow(self.line, view, shift, off_line_speed(shift), cap, EXPERT_GAINS)

    def smoothed_pass(self, view: CarView) -> tuple[Array, Array]:
        """Passing shift moved across gradually (at most shift_rate m/s), and speed cap."""
        target, cap = self.passing_offset(view)
        if self._shift is None or self._shift.shape != target.shape:
            self._shift = np.zeros_like(target)
        step = self.shift_rate / 30.0
        self._shift = self._shift + _clip(target - self._shift, -step, step)
        return self._shift.copy(), cap

    def reset(self, rows: Array | None = None) -> None:
        if self._shift is not None:
            if rows is None:
                self._shift[:] = 0.0
            else:
                self._shift[np.asarray(rows)] = 0.0


@dataclass(frozen=True)
class SkillProfile:
    """Behaviour of a synthetic driver at one skill level (see the module docstring)."""

    reaction_delay: float  # s between seeing and acting
    speed_scale: float  # share of the racing-line speed aimed for
    steer_noise: float  # std of the steering wobble (normalised steer)
    brake_late_mean: float  # m: how late braking points are on average
    brake_late_std: float  # m: spread of the braking point per corner
    aggressiveness: float  # 0-1: throttle with lock, early power out of corners
    odd_overtake_rate: float  # attempts per minute to pass in odd places
    hand_rate: float  # max steering speed (normalised units per second)
    foot_rate: float  # max pedal speed (normalised units per second)


SKILL_PROFILES: dict[int, SkillProfile] = {
    1: SkillProfile(0.40, 0.84, 0.06, 26.0, 16.0, 0.8, 1.5, 2.0, 5.0),
    2: SkillProfile(0.32, 0.88, 0.045, 16.0, 12.0, 0.6, 1.0, 2.3, 6.0),
    3: SkillProfile(0.26, 0.91, 0.03, 9.0, 8.0, 0.45, 0.6, 2.6, 7.0),
    4: SkillProfile(0.20, 0.94, 0.02, 4.0, 5.0, 0.3, 0.3, 2.8, 8.0),
    5: SkillProfile(0.15, 0.97, 0.01, 1.0, 3.0, 0.2, 0.1, 2.8, 10.0),
}
#: Share by which errors shrink per completed session (practice effect).
SESSION_IMPROVEMENT = 0.08


def skill_profile(skill: int, session: int = 0) -> SkillProfile:
    """The profile of a skill level (1-5) in its ``session``-th session (0-based)."""
    if skill not in SKILL_PROFILES:
        raise ValueError(f"skill must be 1-5, got {skill}")
    if session < 0:
        raise ValueError("session must be >= 0")
    base = SKILL_PROFILES[skill]
    k = (1.0 - SESSION_IMPROVEMENT) ** session
    return replace(
        base,
        reaction_delay=base.reaction_delay * (0.5 + 0.5 * k),
        speed_scale=min(base.speed_scale + 0.01 * session, 0.98),
        steer_noise=base.steer_noise * k,
        brake_late_mean=base.brake_late_mean * k,
        brake_late_std=base.brake_late_std * k,
        odd_overtake_rate=base.odd_overtake_rate * k,
    )


def novice_gains(p: SkillProfile) -> FollowerGains:
    """The line follower's tuning for a synthetic person: aggressiveness feeds throttle in
    with lock and lifts less off line; the reaction delay reads speed and curvature later."""
    return FollowerGains(
        lock_throttle=1.3 + 0.7 * p.aggressiveness,
        drift_lift=0.4 * (1.0 - p.aggressiveness),
        throttle_gain=0.5 + 0.5 * p.aggressiveness,
        speed_preview=0.25 + p.reaction_delay,
        feedforward_time=0.15 + 0.5 * p.reaction_delay,
    )


class SyntheticDriver(Driver):
    """A synthetic human: line following with delay, noise, late braking and odd passes.

    Parameters
    ----------
    line : the racing line the driver follows (the paper's colour-coded reference path).
    skill : 1 (no driving experience) to 5 (real racing experience).
    n_cars : how many cars this driver object drives (one person per car).
    session : 0-based session index; errors shrink a little each session.
    seed : seed of the driver's randomness.
    control_hz : the rate ``act`` is called at.
    personas : optional person index of each car (length ``n_cars``). Cars of one persona
        share every random draw (noise, braking errors, odd passes): the same person driving
        several cars, e.g. one per filter condition, so that conditions are compared on
        common random numbers. Default: every car its own person.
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
    ) -> None:
        self.line = line
        self.skill = skill
        self.profile = skill_profile(skill, session)
        self.n = n_cars
        self.personas = np.arange(n_cars) if personas is None else np.asarray(personas, np.int64)
        if self.personas.shape != (n_cars,) or (self.personas < 0).any():
            raise ValueError(f"personas must be {n_cars} indices >= 0")
        self.n_personas = int(self.personas.max()) + 1
        #: Every car its own person (the usual case): draws need no spreading over cars.
        self._own_person = self.n_personas == n_cars and bool(
            (self.personas == np.arange(n_cars)).all()
        )
        self.dt = 1.0 / control_hz
        self.rng = np.random.default_rng(seed)
        p = self.profile
        self.gains = novice_gains(p)
        self.passer = OvertakingDriver(line, engage=45.0)
        self.delay_steps = max(round(p.reaction_delay / self.dt), 0)
        # Per-tick constants of ``act`` (the same values it computed every tick before).
        self._noise_gain = p.steer_noise * np.sqrt(2 * self.dt)
        self._limit = np.array([p.hand_rate, p.foot_rate, p.foot_rate]) * self.dt
        self.reset()

    def reset(self, rows: Array | None = None) -> None:
        """Forget memory of all cars (or of ``rows``) after a reset."""
        if rows is None:
            self.noise = np.zeros(self.n)
            self.late = self._draw_late()
            self.in_brake = np.zeros(self.n, bool)
            self.passing = np.zeros(self.n)
            self.out = np.tile([0.0, -1.0, -1.0], (self.n, 1))
            self.queue: deque[Array] = deque(maxlen=self.delay_steps + 1)
            self.passer.reset()
            return
        rows = np.asarray(rows)
        self.noise[rows] = 0.0
        self.passing[rows] = 0.0
        self.passer.reset(rows)
        self.out[rows] = [0.0, -1.0, -1.0]
        for item in self.queue:
            item[rows] = [0.0, -1.0, -1.0]

    def _draw_late(self) -> Array:
        p = self.profile
        late = self.rng.normal(p.brake_late_mean, p.brake_late_std, self.n_personas)
        return self._spread(np.maximum(late, -5.0))

    def _uniform(self) -> Array:
        """One uniform draw per persona, given to each of its cars."""
        return self._spread(self.rng.random(self.n_personas))

    def _spread(self, per_persona: Array) -> Array:
        """Per-persona values given to each car of that persona."""
        return per_persona if self._own_person else per_persona[self.personas]

    def act(self, view: CarView) -> Array:
        p = self.profile
        # A new late-braking error at the start of every braking zone. The draw is made
        # every tick, so that no car's driving changes the random numbers of another.
        braking = self.line.phase[self.line.track.index_of(view.s + 40.0)] == BRAKE
        new_zone = braking & ~self.in_brake
        self.late = np.where(new_zone, self._draw_late(), self.late)
        self.in_brake = braking
        # Odd overtakes: now and then pass a car ahead wherever it is.
        near = (view.opp_ds > 0.0) & (view.opp_ds < 40.0)
        start = near & (self._uniform() < p.odd_overtake_rate / 60.0 * self.dt)
        side = np.where(self._uniform() < 0.5, -1.0, 1.0)
        self.passing = np.where(start, side * 4.2, np.where(near, self.passing, 0.0))
        # Otherwise passes are set up where the road is straight, or the driver follows.
        shift, cap = self.passer.smoothed_pass(view)
        odd = view.opp_n + self.passing - self.line.offset_at(view.s)
        oddly = self.passing != 0.0
        shift = np.where(oddly, odd, shift)
        cap = np.where(oddly, np.inf, cap)
        scale = p.speed_scale * off_line_speed(shift)
        target = self._follow(view, shift, scale, cap, self.late * braking)
        # Steering wobble: an Ornstein-Uhlenbeck process with a ~1 s time constant.
        self.noise += -self.noise * self.dt + self._noise_gain * self._spread(
            self.rng.standard_normal(self.n_personas)
        )
        target[:, 0] = _clip(target[:, 0] + self.noise, -1.0, 1.0)
        # Reaction delay on the pedals: braking and throttle answer what was seen
        # delay_steps ago. Steering is a continuous tracking task that people do by
        # preview, so it is not delayed (its error shows up as noise and late corrections).
        self.queue.append(target)
        delayed = target.copy()
        delayed[:, 1:] = self.queue[0][:, 1:]
        # Hands and feet move smoothly and no faster than their rate limits.
        limit = self._limit
        self.out = self.out + _clip(delayed - self.out, -limit, limit)
        return self.out.copy()

    def _follow(self, view: CarView, shift: Array, scale: Array, cap: Array, late: Array) -> Array:
        """The line follower's absolute inputs for this tick's aims: the hook where a driver
        family (``hcsf.sim.people``) adds errors that build over seconds."""
        return follow(self.line, view, shift, scale, cap, self.gains, late)

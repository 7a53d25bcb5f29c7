"""Opponent cars: drive the racing line at a strength, defend it with an aggression.

Strength scales the speed profile (the paper's 50%: 85% of the car's profile),
aggression is the share of the lateral gap to a following ego car that the
opponent moves across to block (the paper's 30%). Opponents brake behind an ego
car that is in their way. All opponents of all environments are handled at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from hcsf.sim import kernels
from hcsf.sim.follower import FollowerGains, follow_rows
from hcsf.sim.raceline import RacingLine
from hcsf.sim.track import Array


@dataclass(frozen=True)
class OpponentStyle:
    """How opponents drive: strength and aggression in [0, 1] (paper: 0.5 and 0.3)."""

    strength: float = 0.5
    aggression: float = 0.3
    defend_range: float = 30.0  # m behind the opponent where it starts to defend
    follow_range: float = 150.0  # m ahead within which it reacts to the ego car
    follow_decel: float = 6.0  # m/s^2 it plans to brake with behind the ego car
    follow_gap: float = 12.0  # m it keeps behind an ego car in its lane

    def __post_init__(self) -> None:
        for name in ("strength", "aggression"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"opponent {name} must be in [0, 1], got {value}")

    @property
    def speed_scale(self) -> float:
        """Share of the racing-line speed the opponent aims for."""
        return 0.7 + 0.3 * self.strength


def opponent_inputs(line: RacingLine, cars: Array, ego: Array, style: OpponentStyle) -> Array:
    """Absolute inputs (K, 3) for K opponents.

    ``cars`` is the (7, K) line-follower matrix of the opponents (``follower.car_rows``);
    ``ego`` is (3, K): the ego car's arc length minus the opponent's (+ = ego ahead,
    wrapped to +-L/2), its lateral offset and its speed. An opponent moves a share
    ``aggression`` of the way across to block an ego car close behind, and caps its
    speed to stop in time behind a slower ego car in its lane ahead.
    """
    track = line.track
    aims = np.empty((4, cars.shape[1]))
    kernels.opponent_aims(
        cars,
        ego,
        line.offset,
        track.wl,
        track.wr,
        1.0 / track.ds,
        line.edge_margin,
        _style_vector(style),
        aims,
    )
    return follow_rows(line, cars, aims, FollowerGains())


@lru_cache(maxsize=32)
def _style_vector(style: OpponentStyle) -> Array:
    """The style in the order ``kernels.opponent_aims`` reads it."""
    return np.array(
        [
            style.aggression,
            style.defend_range,
            style.follow_range,
            style.follow_decel,
            style.follow_gap,
            style.speed_scale,
        ]
    )

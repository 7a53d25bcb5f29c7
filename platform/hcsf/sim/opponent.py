"""Opponent cars: drive the racing line at a strength, defend it with an aggression.

Strength scales the speed profile (the paper's 50%: 85% of the car's profile),
aggression is the share of the lateral gap to a following ego car that the
opponent moves across to block (the paper's 30%). Opponents brake behind an ego
car that is in their way. All opponents of all environments are handled at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hcsf.sim.follower import CarView, FollowerGains, follow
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


def opponent_inputs(line: RacingLine, view: CarView, style: OpponentStyle) -> Array:
    """Absolute inputs (K, 3) for K opponents; ``view.opp_*`` describe the ego car.

    ``view.opp_ds`` is the ego's arc length minus the opponent's (+ = ego ahead).
    """
    track = line.track
    own_line = line.offset_at(view.s)
    ego_behind = (view.opp_ds < 0.0) & (view.opp_ds > -style.defend_range)
    wl, wr = track.widths_at(view.s)
    margin = line.edge_margin
    block = np.clip(view.opp_n, -wr + margin, wl - margin) - own_line
    offset = np.where(ego_behind, style.aggression * block, 0.0)
    in_lane = np.abs(view.opp_n - view.n) < 2.6
    ahead = (view.opp_ds > 0.0) & (view.opp_ds < style.follow_range) & in_lane
    # Brake in time for a slower (or stopped) ego car in the lane ahead.
    room = view.opp_ds - style.follow_gap - 0.5 * view.speed
    lead = np.sqrt(view.opp_speed**2 + 2.0 * style.follow_decel * np.maximum(room, 0.0))
    cap = np.where(room > 0.0, lead, np.maximum(view.opp_speed + 0.5 * room, 0.0))
    cap = np.where(ahead, cap, np.inf)
    gains = FollowerGains()
    return follow(line, view, offset, style.speed_scale, cap, gains)

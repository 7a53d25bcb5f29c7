"""A quick check of a track: geometry summary and one lap of the scripted expert."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.drivers import ExpertDriver
from hcsf.sim.track import Track
from hcsf.sim.vehicle import GT3, VehicleParams

#: A stretch tighter than this radius (m) counts as a corner.
CORNER_RADIUS = 200.0


@dataclass(frozen=True)
class TrackSummary:
    """What ``hcsf track info`` prints."""

    name: str
    length: float
    width_min: float
    width_max: float
    corners: int
    tightest_radius: float
    has_reference_line: bool
    expert_lap_time: float | None
    expert_failures: int
    problem: str | None  # why the expert could not lap, if it could not

    def lines(self) -> list[str]:
        """Human-readable report lines."""
        out = [
            f"track: {self.name}",
            f"length: {self.length:.1f} m",
            f"width: {self.width_min:.1f}-{self.width_max:.1f} m",
            f"corners: {self.corners} (radius < {CORNER_RADIUS:.0f} m)",
            f"tightest radius: {self.tightest_radius:.1f} m",
            f"reference line: {'from the file' if self.has_reference_line else 'computed'}",
        ]
        if self.expert_lap_time is not None:
            out.append(f"expert lap: {self.expert_lap_time:.2f} s (GT3, standing start)")
        else:
            out.append(f"expert lap: none ({self.problem})")
        out.append(f"expert failures over the lap: {self.expert_failures}")
        return out


def count_corners(track: Track, radius: float = CORNER_RADIUS, merge: float = 30.0) -> int:
    """Number of separate stretches tighter than ``radius`` (gaps under ``merge`` m joined)."""
    tight = np.abs(track.curvature) > 1.0 / radius
    if tight.all():
        return 1
    if not tight.any():
        return 0
    # Rotate so the lap starts outside a corner, then find the runs.
    start = int(np.argmin(tight))
    t = np.roll(tight, -start).astype(int)
    edges = np.diff(np.concatenate([[0], t, [0]]))
    begins, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    gaps = (begins[1:] - ends[:-1]) * track.ds
    lengths = (ends - begins) * track.ds
    count = int(np.sum(lengths >= 5.0))
    return max(count - int(np.sum(gaps < merge)), 1)


def expert_lap(
    track: Track, car: VehicleParams = GT3, time_limit: float | None = None
) -> tuple[float | None, int, str | None]:
    """Drive one lap with the scripted expert: (lap time or None, failures, problem)."""
    core = BatchedRaceCore(track, 1, CoreConfig(ego=car, n_opponents=0), seed=0)
    core.reset()
    expert = ExpertDriver(core.line)
    limit = time_limit or max(3.0 * core.line.lap_time, 120.0)
    failures = 0
    for _ in range(int(limit * core.config.control_hz)):
        _, _, terminated, truncated, info = core.step(expert.action(core.view(), core.controls[:1]))
        failures += int(info["failure"][0])
        if info["lap_completed"][0]:
            return float(info["last_lap_time"][0]), failures, None
        if terminated[0] or truncated[0]:
            core.reset_envs([0])
            expert.reset()
    where = float(core.s[0])
    return None, failures, f"no lap within {limit:.0f} s; stuck near s = {where:.0f} m"


def describe_track(track: Track, car: VehicleParams = GT3) -> TrackSummary:
    """Summarise a track and try one expert lap on it."""
    width = track.wl + track.wr
    kmax = float(np.abs(track.curvature).max())
    lap, failures, problem = None, 0, None
    need = car.body_width + 0.5
    if width.min() < need:
        problem = f"track narrower ({width.min():.1f} m) than the car needs ({need:.1f} m)"
    else:
        lap, failures, problem = expert_lap(track, car)
    return TrackSummary(
        name=track.name,
        length=track.length,
        width_min=float(width.min()),
        width_max=float(width.max()),
        corners=count_corners(track),
        tightest_radius=1.0 / kmax if kmax > 0 else float("inf"),
        has_reference_line=track.reference_xy is not None,
        expert_lap_time=lap,
        expert_failures=failures,
        problem=problem,
    )

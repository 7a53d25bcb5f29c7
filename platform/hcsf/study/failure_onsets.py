"""How failures begin: built up over seconds (rising risk) or a last-second slip (issue 32).

For each failure of a simulated drive, `failure_onsets` looks back from the failure at two
signs of risk and measures how long each had lasted without a break:

- **over speed**: the car is faster than the corner allows, i.e. than the racing line's speed
  profile at the car's full grip (`allowed_speed`: from the line's curvature and the car's
  grip and braking limits, the fastest the car can be at each point and still make the
  corners ahead braking at the limit);
- **margin falling**: the safety margin (distance to the nearest edge or opponent) is lower
  than it was ``MARGIN_LAG_S`` earlier.

A failure is *preceded by rising risk* when either sign had held for at least
``RISING_S`` (1 s) up to the failure. For comparison with issue 32's figure for today's
drivers, ``steer_jump`` says whether the driver's steering increment reached
``STEER_JUMP`` (0.7) in the last second.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from hcsf.sim.core import CoreConfig
from hcsf.sim.raceline import compute_racing_line
from hcsf.sim.track import Array, Track
from hcsf.sim.vehicle import VehicleParams
from hcsf.study.simulated_drive import DriveRecord

RISING_S = 1.0  # s of rising risk that make a failure "built up"
MARGIN_LAG_S = 0.1  # s: the margin is falling when below its value this long before
STEER_JUMP = 0.7  # steering increment of a slip (issue 32: 97% of today's failures)
ONSET_COLUMNS = (
    "participant",
    "t",
    "over_speed_s",
    "margin_falling_s",
    "rising_s",
    "rising",
    "steer_jump",
)


def allowed_speed(track: Track, car: VehicleParams | None = None) -> Array:
    """The fastest the car may be at each track point and still make the corners ahead
    (the racing line's speed profile at the car's full grip), m/s per table point."""
    return compute_racing_line(track, car or CoreConfig().ego, grip=1.0).speed


def _run_back(flags: Array, dt: float) -> float:
    """Seconds the ``flags`` have held without a break up to their last entry."""
    off = np.flatnonzero(~flags)
    held = flags.size if not off.size else flags.size - 1 - int(off[-1])
    return held * dt


def failure_onsets(
    record: DriveRecord, track: Track, limit: Array | None = None, lookback_s: float = 5.0
) -> pd.DataFrame:
    """One row per failure (`ONSET_COLUMNS`): how long over speed and a falling margin had
    lasted up to it, whether either lasted ``RISING_S`` (``rising``), and whether a steering
    increment of ``STEER_JUMP`` or more came in the last second (``steer_jump``).

    The look-back covers ``lookback_s`` seconds and stops at the car's previous reset.
    ``limit`` is `allowed_speed` of the track (computed when not given).
    """
    limit = allowed_speed(track) if limit is None else limit
    failures = record.events[record.events["kind"].isin(["out_of_track", "collision"])]
    resets = record.events[record.events["kind"] == "reset"]
    rows = []
    for code, steps in record.steps.groupby("participant", sort=False):
        t_fail = failures.loc[failures["participant"] == code, "t"].to_numpy()
        if not t_fail.size:
            continue
        t_reset = np.sort(resets.loc[resets["participant"] == code, "t"].to_numpy())
        t = steps["t"].to_numpy()
        dt = float(t[1] - t[0]) if t.size > 1 else 1.0 / 30.0
        lag = max(round(MARGIN_LAG_S / dt), 1)
        s = track.project(steps["x"].to_numpy(), steps["y"].to_numpy()).s
        over = steps["speed"].to_numpy() > track.sample(limit, s)
        margin = steps["margin"].to_numpy()
        falling = np.zeros(margin.size, bool)
        falling[lag:] = margin[lag:] < margin[:-lag]
        steer = np.abs(steps["human_steer"].to_numpy())
        for tf in t_fail:
            before = t_reset[t_reset < tf]
            start = max(tf - lookback_s, before[-1] if before.size else -np.inf)
            window = (t >= start) & (t < tf)
            o, f = over[window], falling[window]
            rising_s = _run_back(o | f, dt)
            last = (t >= tf - 1.0) & window
            rows.append((
                code, float(tf), _run_back(o, dt), _run_back(f, dt), rising_s,
                rising_s >= RISING_S - 1e-9, bool((steer[last] >= STEER_JUMP).any()),
            ))  # fmt: skip
    return pd.DataFrame(rows, columns=list(ONSET_COLUMNS))


def onset_summary(onsets: pd.DataFrame) -> dict[str, float]:
    """The shares the check reports: failures preceded by rising risk (and by each sign),
    and failures with a steering jump in their last second."""
    n = len(onsets)
    if not n:
        return {"failures": 0, "rising": np.nan, "over_speed": np.nan, "margin_falling": np.nan,
                "steer_jump": np.nan}  # fmt: skip
    return {
        "failures": n,
        "rising": float(onsets["rising"].mean()),
        "over_speed": float((onsets["over_speed_s"] >= RISING_S - 1e-9).mean()),
        "margin_falling": float((onsets["margin_falling_s"] >= RISING_S - 1e-9).mean()),
        "steer_jump": float(onsets["steer_jump"].mean()),
    }

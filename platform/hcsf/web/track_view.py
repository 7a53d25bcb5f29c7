"""The rig's track as the drive view and the replay draw it: the embedded rig's circuit and its
reference path, loaded once, as plain lists for the page (``/drive/track.json``, and inlined in
a replay's self-contained file). Its own module so that both routers use it without importing
each other."""

from __future__ import annotations

import json
from functools import lru_cache
from typing import Any

import numpy as np

TRACK_STEP_M = 2.0
"""Spacing of the centre-line points sent to the page."""
ARROW_SPACING_M = 12.0
"""Spacing of the reference path's arrowheads on the road."""


@lru_cache(maxsize=1)
def rig_track():
    """The embedded rig's circuit (the live host drives it); loaded once, off the event loop."""
    from hcsf.sim.track_io import default_circuit

    return default_circuit()


@lru_cache(maxsize=1)
def rig_geometry() -> bytes:
    """The embedded rig's circuit and its GT3's reference path, as the page's JSON."""
    from hcsf.rig.embedded import session_config
    from hcsf.sim.core import racing_line

    track = rig_track()
    config = session_config()
    line = racing_line(track, config.ego, config.line_grip)
    return json.dumps(track_geometry(track, line)).encode()


def track_geometry(track, line, step_m: float = TRACK_STEP_M) -> dict[str, Any]:
    """Plain lists for the page: centre line (x, y), left/right widths, heading, and the
    reference path's arrowheads (x, y, heading, phase: +1 accelerate, -1 brake, 0 hold).

    ``track`` is a ``hcsf.sim.track.Track``, ``line`` its ``RacingLine``.
    """
    every = max(1, round(step_m / track.ds))
    idx = np.arange(0, track.n_points, every)
    arrows = np.arange(0, track.n_points, max(1, round(ARROW_SPACING_M / track.ds)))

    def r(a) -> list[float]:
        return [round(float(v), 3) for v in a]

    return {
        "name": track.name,
        "length_m": round(track.length, 2),
        "centre": {"x": r(track.cx[idx]), "y": r(track.cy[idx])},
        "width_left": r(track.wl[idx]),
        "width_right": r(track.wr[idx]),
        "heading": r(track.heading[idx]),
        "reference": {
            "x": r(line.x[arrows]), "y": r(line.y[arrows]),
            "heading": r(line.heading[arrows]),
            "phase": [int(p) for p in line.phase[arrows]],
        },
    }  # fmt: skip

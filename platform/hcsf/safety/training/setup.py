"""The track a training run drives, by name or file.

What a monitor is trained for (layout, car, track) and how the run time checks it live in
:mod:`hcsf.safety.loading`, which training uses and which never imports training.
"""

from __future__ import annotations

from pathlib import Path

from hcsf.errors import HcsfError
from hcsf.sim.track import Track
from hcsf.sim.track_io import TrackFileError, default_circuit, load_track


def open_track(spec: str) -> Track:
    """The shipped circuit for ``"default"``, else the track file at ``spec``."""
    if spec == "default":
        return default_circuit()
    try:
        return load_track(Path(spec))
    except (TrackFileError, OSError) as exc:
        raise HcsfError(f"track {spec!r}: {exc}") from None

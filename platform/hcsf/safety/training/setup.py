"""What a monitor is trained for: the observation layout, the car and the track, by name.

The monitor file records these (docs/safety.md, "File format"); the filters load a monitor only
when they match. The layout hash covers every observation name and scale, so a change to the
simulator's observation is caught even when its id is not bumped.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from hcsf.errors import HcsfError
from hcsf.safety.monitor import SafetyMonitor
from hcsf.sim import observation as ob
from hcsf.sim.track import Track
from hcsf.sim.track_io import TrackFileError, default_circuit, load_track
from hcsf.sim.vehicle import GT3

OBS_LAYOUT_ID = "paper-133-v1"


def obs_layout_hash() -> str:
    """sha256 over the observation's names and scales, in order."""
    h = hashlib.sha256()
    for name, scale in zip(ob.OBS_NAMES, np.asarray(ob.OBS_SCALE, float), strict=True):
        h.update(f"{name}|{scale!r};".encode())
    return h.hexdigest()


def car_id() -> str:
    """Name of the ego car the simulator drives (the GT3)."""
    return GT3.name


def open_track(spec: str) -> Track:
    """The shipped circuit for ``"default"``, else the track file at ``spec``."""
    if spec == "default":
        return default_circuit()
    try:
        return load_track(Path(spec))
    except (TrackFileError, OSError) as exc:
        raise HcsfError(f"track {spec!r}: {exc}") from None


def monitor_expectation(track: Track) -> dict[str, object]:
    """The fields a monitor file must hold to drive this simulator's car on ``track``."""
    return {
        "obs_layout_id": OBS_LAYOUT_ID,
        "obs_layout_hash": obs_layout_hash(),
        "obs_dim": ob.OBS_DIM,
        "action_dim": 3,
        "car_id": car_id(),
        "track_id": track.name,
    }


def packaged_monitor() -> Path:
    """The monitor shipped with the package, trained for the default circuit and the GT3."""
    from importlib import resources

    ref = resources.files("hcsf").joinpath("data", "safety", "monitor_hcsf_ring_gt3.safetensors")
    return Path(str(ref))


def load_default_monitor() -> SafetyMonitor:
    """The shipped monitor, checked against this simulator's layout, car and the default circuit.

    Raises
    ------
    MonitorFileError, MonitorMismatchError
        As ``SafetyMonitor.load``.
    """
    return SafetyMonitor.load(packaged_monitor(), **monitor_expectation(default_circuit()))

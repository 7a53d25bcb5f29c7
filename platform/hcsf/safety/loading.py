"""Loading a monitor at run time: the shipped file or a lab's, checked against this simulator.

A monitor file records what it was trained for (docs/safety.md, "File format"): the
observation layout by id and by hash, the car and the track. The filters load a monitor only
when those match; the layout hash covers every observation name and scale, so a change to
the simulator's observation is caught even when its id is not bumped. Nothing here imports
the training package: training writes these fields, the run time checks them.
"""

from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path

import numpy as np

from hcsf.errors import HcsfError
from hcsf.safety.monitor import MonitorFileError, MonitorMismatchError, SafetyMonitor
from hcsf.sim import observation as ob
from hcsf.sim.track import Track
from hcsf.sim.track_io import default_circuit
from hcsf.sim.vehicle import GT3

OBS_LAYOUT_ID = "paper-133-v1"
#: The shipped monitor's file inside the package (trained for the default circuit and the GT3).
PACKAGED_MONITOR = ("data", "safety", "monitor_hcsf_ring_gt3.safetensors")


class MonitorLoadError(HcsfError):
    """A monitor file that cannot be used here: unreadable, or trained for another setup."""


def obs_layout_hash() -> str:
    """sha256 over the observation's names and scales, in order."""
    h = hashlib.sha256()
    for name, scale in zip(ob.OBS_NAMES, np.asarray(ob.OBS_SCALE, float), strict=True):
        h.update(f"{name}|{scale!r};".encode())
    return h.hexdigest()


def car_id() -> str:
    """Name of the ego car the simulator drives (the GT3)."""
    return GT3.name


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
    """Path of the monitor shipped with the package."""
    return Path(str(resources.files("hcsf").joinpath(*PACKAGED_MONITOR)))


def load_monitor(path: Path | None = None, track: Track | None = None) -> SafetyMonitor:
    """The monitor at ``path`` (default: the shipped one), checked for ``track`` (default circuit).

    Raises
    ------
    MonitorLoadError
        One line naming the file and what is wrong with it (unreadable, or trained for
        another layout, car or track).
    """
    path = packaged_monitor() if path is None else path
    track = default_circuit() if track is None else track
    try:
        return SafetyMonitor.load(path, **monitor_expectation(track))
    except (MonitorFileError, MonitorMismatchError) as exc:
        raise MonitorLoadError(str(exc)) from None

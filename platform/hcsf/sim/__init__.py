"""Embedded racing simulator: tracks, a GT3-like car, opponents, the paper's observation.

Public API (see docs/simulator.md and docs/observation.md):

- ``load_track(path)``, ``default_circuit()``, ``Track``: circuits and their geometry.
- ``BatchedRaceCore(track, n_envs)``: N races stepped at once (training).
- ``RaceEnv``, ``RaceVectorEnv``: Gymnasium environments over the core.
- ``ExpertDriver``, ``OvertakingDriver``, ``SyntheticDriver``: drivers giving
  absolute inputs; ``increment_from_absolute`` / ``absolute_from_increment`` convert.
- ``OBS_DIM``, ``OBS_NAMES``, ``OBS_SCALE``: the 133-value observation layout.

The simulator knows nothing of safety filters, the web or the store.
"""

from hcsf.sim.controls import (
    NEUTRAL,
    RATE,
    absolute_from_increment,
    check_action,
    increment_from_absolute,
)
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.drivers import (
    SKILL_PROFILES,
    Driver,
    ExpertDriver,
    OvertakingDriver,
    SyntheticDriver,
    skill_profile,
)
from hcsf.sim.env import RaceEnv, RaceVectorEnv
from hcsf.sim.follower import CarView
from hcsf.sim.observation import OBS_DIM, OBS_NAMES, OBS_SCALE, OBS_UNITS
from hcsf.sim.opponent import OpponentStyle
from hcsf.sim.raceline import RacingLine, compute_racing_line
from hcsf.sim.track import Track, TrackError
from hcsf.sim.track_io import TrackFileError, default_circuit, load_track
from hcsf.sim.vehicle import GT3, ROADSTER, VehicleParams

__all__ = [
    "GT3",
    "NEUTRAL",
    "OBS_DIM",
    "OBS_NAMES",
    "OBS_SCALE",
    "OBS_UNITS",
    "RATE",
    "ROADSTER",
    "SKILL_PROFILES",
    "BatchedRaceCore",
    "CarView",
    "CoreConfig",
    "Driver",
    "ExpertDriver",
    "OpponentStyle",
    "OvertakingDriver",
    "RaceEnv",
    "RaceVectorEnv",
    "RacingLine",
    "SyntheticDriver",
    "Track",
    "TrackError",
    "TrackFileError",
    "VehicleParams",
    "absolute_from_increment",
    "check_action",
    "compute_racing_line",
    "default_circuit",
    "increment_from_absolute",
    "load_track",
    "skill_profile",
]

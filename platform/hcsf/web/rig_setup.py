"""What a live session drives with, opened the one way for `hcsf session run` and `hcsf serve`:
the rig (``embedded`` or ``assetto-corsa``), this PC's wheel (calibrated by the drive view's
calibration) and the session's monitor, each refused in one clear line (the same line from
the command line and on the dashboard)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from hcsf.errors import HcsfError

if TYPE_CHECKING:  # the rigs load numba, the monitor torch: only when a session is prepared
    from hcsf.rig import AcConfig, Rig
    from hcsf.rig.wheel import WheelInput
    from hcsf.safety.monitor import SafetyMonitor
    from hcsf.sim.track import Track

RIG_KINDS = ("embedded", "assetto-corsa")


def check_rig_kind(kind: str) -> str:
    """``embedded`` or ``assetto-corsa``; anything else is refused."""
    if kind not in RIG_KINDS:
        raise HcsfError(f"--rig must be one of {', '.join(RIG_KINDS)}, got {kind!r}")
    return kind


def wheel_name(spec: str) -> str | None:
    """``wheel`` → None (the first wheel), ``wheel:NAME`` → NAME; anything else is refused."""
    kind, _, name = spec.partition(":")
    if kind != "wheel" or (spec.endswith(":") and not name):
        raise HcsfError(f"--input must be wheel or wheel:NAME, got {spec!r}")
    return name or None


def load_wheel(data_dir: Path, spec: str) -> WheelInput:
    """The wheel of ``--input``, calibrated by the rig's stored calibration (one clear error
    when there is none, it is damaged, SDL2 is missing or the device is not connected)."""
    from hcsf.rig.wheel import WheelError, WheelInput
    from hcsf.web.calibration import CalibrationError, calibration_path, load_calibration

    name = wheel_name(spec)
    try:
        stored = load_calibration(data_dir)
    except CalibrationError as exc:
        raise HcsfError(str(exc)) from None
    if stored is None:
        raise HcsfError(
            f"the wheel is not calibrated ({calibration_path(data_dir)} does not exist): "
            "calibrate it once on the drive view's /drive/calibrate (`hcsf serve`)"
        )
    try:
        return WheelInput(stored.calibration, name)
    except WheelError as exc:
        raise HcsfError(f"--input {spec}: {exc}") from None


def open_rig(kind: str, seed: int, ac: AcConfig | None = None, ac_track: Path | None = None) -> Rig:
    """The rig of ``--rig`` (Assetto Corsa at ``ac``'s host and ports); a rig that cannot be
    reached, or a plugin that ignores controls or runs at a rate it cannot keep, is one line."""
    from hcsf.rig import AcConfig, AssettoCorsaRig, EmbeddedRig, RigError
    from hcsf.sim.track_io import TrackFileError, load_track

    if check_rig_kind(kind) == "embedded":
        return EmbeddedRig(seed=seed)
    try:
        track = None if ac_track is None else load_track(ac_track)
        return AssettoCorsaRig(ac or AcConfig(), track=track)
    except (RigError, TrackFileError) as exc:
        raise HcsfError(f"Assetto Corsa rig: {exc}") from None


def session_monitor(path: Path | None, track: Track, kind: str) -> SafetyMonitor | None:
    """The monitor of a session on ``track`` (``path``, default the shipped one): an unassisted
    session (filter kind ``none``) needs none of its track (Q and V are then not logged); an
    assisted one without one is refused, naming the command that trains one."""
    from hcsf.safety.loading import MonitorLoadError, load_monitor, packaged_monitor

    try:
        return load_monitor(path if path is not None else packaged_monitor(), track)
    except MonitorLoadError as exc:
        if kind == "none":
            return None
        raise HcsfError(
            f"no monitor for track {track.name!r} ({exc}): train one in the embedded simulator "
            "with `hcsf train --track FILE` (FILE: the track as a CSV, e.g. the one the "
            "plugin describes), export it with `hcsf export-monitor` and pass it with --monitor"
        ) from None

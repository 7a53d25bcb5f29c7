"""What a `session run` drives with: the input source (this PC's wheel or a synthetic driver),
the rig of ``--rig`` and the session's monitor, each opened with one clear error."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

from hcsf.cli.monitor import monitor_for
from hcsf.errors import HcsfError

if TYPE_CHECKING:
    from hcsf.safety.monitor import SafetyMonitor
    from hcsf.sim.track import Track


def wheel_name(spec: str) -> str | None:
    """``wheel`` → None (the first wheel), ``wheel:NAME`` → NAME; anything else is refused."""
    kind, _, name = spec.partition(":")
    if kind != "wheel" or (spec.endswith(":") and not name):
        raise HcsfError(f"--input must be wheel or wheel:NAME, got {spec!r}")
    return name or None


def check_source(driver: str | None, input_spec: str | None) -> None:
    """Exactly one of --driver and --input."""
    if driver is None and input_spec is None:
        raise HcsfError(
            "no input source: pass --input wheel[:NAME] to drive with this PC's wheel and pedals "
            "or --driver synthetic:SKILL for a synthetic driver (a person also drives through "
            "the browser drive view, `hcsf serve`)"
        )
    if driver is not None and input_spec is not None:
        raise HcsfError("--driver and --input are two input sources: pass one of them")


def open_wheel(data_dir: Path, spec: str):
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
        wheel = WheelInput(stored.calibration, name)
    except WheelError as exc:
        raise HcsfError(f"--input {spec}: {exc}") from None
    typer.echo(f"reading the wheel {wheel.device}", err=True)
    return wheel


def synthetic_source(rig, skill: int | None, number: int, seed: int):
    """The synthetic driver of ``skill`` in its ``number``-th session."""
    from hcsf.rig import SyntheticInput

    assert skill is not None  # check_source: a driver when there is no wheel
    return SyntheticInput.of_skill(rig, skill, session=number - 1, seed=seed)


def open_rig(kind: str, seed: int, ac_host: str, ac_track: Path | None = None):
    """The rig of ``--rig``; a rig that cannot be reached is one clear error."""
    from hcsf.rig import AcConfig, AssettoCorsaRig, EmbeddedRig, RigError
    from hcsf.sim.track_io import TrackFileError, load_track

    if kind == "embedded":
        return EmbeddedRig(seed=seed)
    try:
        track = None if ac_track is None else load_track(ac_track)
        return AssettoCorsaRig(AcConfig(host=ac_host), track=track)
    except (RigError, TrackFileError) as exc:
        raise HcsfError(f"Assetto Corsa rig: {exc}") from None


def session_monitor(path: Path | None, track: Track, kind: str) -> SafetyMonitor | None:
    """The monitor of a session on ``track``: an unassisted one (kind ``none``) needs none of
    its track (Q and V are then not logged); an assisted one without one is refused, naming
    the command that trains one."""
    from hcsf.safety.loading import MonitorLoadError

    try:
        return monitor_for(path, track)
    except MonitorLoadError as exc:
        if kind == "none":
            return None
        raise HcsfError(
            f"no monitor for track {track.name!r} ({exc}): train one in the embedded simulator "
            "with `hcsf train --track FILE` (FILE: the track as a CSV, e.g. the one the "
            "plugin describes), export it with `hcsf export-monitor` and pass it with --monitor"
        ) from None

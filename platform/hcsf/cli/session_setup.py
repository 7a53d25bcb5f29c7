"""What a `session run` drives with: the input source (this PC's wheel or a synthetic driver),
the rig of ``--rig`` and the session's monitor, each opened with one clear error (the rig,
wheel and monitor by ``hcsf.web.rig_setup``, as `hcsf serve --rig` opens them)."""

from __future__ import annotations

from pathlib import Path

import typer

from hcsf.errors import HcsfError
from hcsf.web.rig_setup import load_wheel, session_monitor, wheel_name

__all__ = ["check_source", "open_rig", "open_wheel", "session_monitor", "synthetic_source",
           "wheel_name"]  # fmt: skip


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
    """The wheel of ``--input`` (``load_wheel``), saying on stderr which device it reads."""
    wheel = load_wheel(data_dir, spec)
    typer.echo(f"reading the wheel {wheel.device}", err=True)
    return wheel


def synthetic_source(rig, skill: int | None, number: int, seed: int):
    """The synthetic driver of ``skill`` in its ``number``-th session."""
    from hcsf.rig import SyntheticInput

    assert skill is not None  # check_source: a driver when there is no wheel
    return SyntheticInput.of_skill(rig, skill, session=number - 1, seed=seed)


def open_rig(kind: str, seed: int, ac_host: str, ac_track: Path | None = None):
    """The rig of ``--rig``, Assetto Corsa's plugin at ``ac_host`` (its default ports)."""
    from hcsf.rig import AcConfig
    from hcsf.web.rig_setup import open_rig as open_kind

    return open_kind(kind, seed, AcConfig(host=ac_host), ac_track)

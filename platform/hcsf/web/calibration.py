"""The rig's wheel and pedal calibration: which gamepad axis is which, their ends, dead zones.

A steering wheel and pedals reach the browser as one gamepad whose axes read [-1, 1] in
whatever direction the maker chose. The experimenter runs the calibration page once per rig
(``/drive/calibrate``): turn the wheel to each lock, press each pedal; the page records each
axis's index and ends and the dead zones, and the drive view maps raw axes with them
(``static/drive/input.js``). Inversion follows from the ends: a pedal whose ``pressed`` end is
below its ``released`` end is an inverted axis, and is mapped so.

It is stored as one JSON file with the rig's settings, under the data folder
(``<data_dir>/rig/input-calibration.json``), written atomically; saving is an audit row.
A file that does not validate is reported, never silently replaced by defaults.
"""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from hcsf.errors import HcsfError
from hcsf.files import write_atomic

CALIBRATION_FILE = Path("rig") / "input-calibration.json"
"""Where the calibration lives, relative to the data folder."""

Position = Annotated[float, Field(ge=-1.0, le=1.0, allow_inf_nan=False)]
DeadZone = Annotated[float, Field(ge=0.0, le=0.5, allow_inf_nan=False)]
AxisIndex = Annotated[int, Field(ge=0, le=31)]
MIN_TRAVEL = 0.2
"""The least an axis must move between its ends for a calibration to be accepted."""


class CalibrationError(HcsfError):
    """A calibration that cannot be used (refused on save, or a damaged file)."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class SteerAxis(_Strict):
    """The wheel: its axis, the raw readings at full left lock, centre and full right lock."""

    axis: AxisIndex
    left: Position
    centre: Position
    right: Position
    dead_zone: DeadZone = 0.02

    @model_validator(mode="after")
    def _centre_between(self) -> SteerAxis:
        lo, hi = sorted((self.left, self.right))
        if hi - lo < MIN_TRAVEL:
            raise ValueError(f"the wheel's axis moved only {hi - lo:.2f} between the locks")
        if not lo < self.centre < hi:
            raise ValueError("the wheel's centre reading is not between its two locks")
        return self


class PedalAxis(_Strict):
    """A pedal: its axis and the raw readings released and fully pressed."""

    axis: AxisIndex
    released: Position
    pressed: Position
    dead_zone: DeadZone = 0.05

    @model_validator(mode="after")
    def _travels(self) -> PedalAxis:
        if abs(self.pressed - self.released) < MIN_TRAVEL:
            travel = abs(self.pressed - self.released)
            raise ValueError(f"the pedal's axis moved only {travel:.2f} when pressed")
        return self

    @property
    def inverted(self) -> bool:
        return self.pressed < self.released


class Calibration(_Strict):
    """One rig's gamepad mapping, as the calibration page posts it."""

    device: Annotated[str, Field(min_length=1, max_length=200)]
    steer: SteerAxis
    throttle: PedalAxis
    brake: PedalAxis

    @model_validator(mode="after")
    def _distinct_axes(self) -> Calibration:
        axes = {"steer": self.steer.axis, "throttle": self.throttle.axis, "brake": self.brake.axis}
        if len(set(axes.values())) < 3:
            raise ValueError(f"two controls on one axis: {axes}")
        return self


class StoredCalibration(_Strict):
    """The file: the calibration with who saved it and when."""

    calibration: Calibration
    saved_at: datetime
    saved_by: str


def calibration_path(data_dir: Path) -> Path:
    return data_dir / CALIBRATION_FILE


def parse_calibration(data: object) -> Calibration:
    """The posted calibration, or ``CalibrationError`` with a one-line reason."""
    try:
        return Calibration.model_validate(data)
    except ValidationError as exc:
        raise CalibrationError(f"calibration refused: {_first_error(exc)}") from None


def load_calibration(data_dir: Path) -> StoredCalibration | None:
    """The rig's stored calibration, None before the first one, ``CalibrationError`` if damaged."""
    path = calibration_path(data_dir)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    try:
        return StoredCalibration.model_validate_json(text, strict=False)
    except ValidationError as exc:
        raise CalibrationError(
            f"{path} is not a valid calibration ({_first_error(exc)}); run the calibration again"
        ) from None


def save_calibration(data_dir: Path, calibration: Calibration, by: str) -> StoredCalibration:
    """Store ``calibration`` as the rig's (atomically: a crash leaves the old one)."""
    stored = StoredCalibration(calibration=calibration, saved_at=datetime.now(UTC), saved_by=by)
    path = calibration_path(data_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(stored.model_dump(mode="json"), indent=2) + "\n")
    return stored


def _first_error(exc: ValidationError) -> str:
    err = exc.errors()[0]
    where = ".".join(str(p) for p in err["loc"])
    return f"{where}: {err['msg']}" if where else err["msg"]

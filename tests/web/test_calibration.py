"""The rig's wheel and pedal calibration file: validated, stored atomically, damage reported."""

from __future__ import annotations

import pytest

from hcsf.web.calibration import (
    CalibrationError,
    calibration_path,
    load_calibration,
    parse_calibration,
    save_calibration,
)

WHEEL = {
    "device": "Logitech G29 Driving Force Racing Wheel (Vendor: 046d Product: c24f)",
    "steer": {"axis": 0, "left": -1.0, "centre": 0.0, "right": 1.0, "dead_zone": 0.02},
    "throttle": {"axis": 2, "released": 1.0, "pressed": -1.0, "dead_zone": 0.05},
    "brake": {"axis": 3, "released": 1, "pressed": -1, "dead_zone": 0.05},
}


def test_a_calibration_is_stored_with_the_rigs_settings_and_read_back(tmp_path):
    assert load_calibration(tmp_path) is None
    cal = parse_calibration(WHEEL)
    assert cal.throttle.inverted and not cal.steer.left > cal.steer.right
    save_calibration(tmp_path, cal, "alice")
    assert calibration_path(tmp_path) == tmp_path / "rig" / "input-calibration.json"
    stored = load_calibration(tmp_path)
    assert stored is not None and stored.calibration == cal and stored.saved_by == "alice"


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"steer": {**WHEEL["steer"], "right": -0.95}}, "moved only 0.05 between the locks"),
        ({"steer": {**WHEEL["steer"], "centre": 1.0}}, "centre reading is not between"),
        ({"throttle": {**WHEEL["throttle"], "pressed": 0.9}}, "moved only 0.10 when pressed"),
        ({"brake": {**WHEEL["brake"], "axis": 2}}, "two controls on one axis"),
        ({"brake": {**WHEEL["brake"], "dead_zone": 0.9}}, "brake.dead_zone"),
        ({"steer": {**WHEEL["steer"], "axis": "0"}}, "steer.axis"),
        ({"device": ""}, "device"),
        ({"extra": 1}, "extra"),
    ],
)
def test_a_bad_calibration_is_refused_naming_the_problem(change, reason):
    with pytest.raises(CalibrationError, match="calibration refused") as err:
        parse_calibration(WHEEL | change)
    assert reason in str(err.value)


def test_a_damaged_file_is_reported_not_replaced(tmp_path):
    save_calibration(tmp_path, parse_calibration(WHEEL), "alice")
    path = calibration_path(tmp_path)
    path.write_text('{"calibration": {"device": "x"}}', encoding="utf-8")
    with pytest.raises(CalibrationError, match="run the calibration again"):
        load_calibration(tmp_path)
    assert path.read_text(encoding="utf-8") == '{"calibration": {"device": "x"}}'

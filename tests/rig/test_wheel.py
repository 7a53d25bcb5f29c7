"""The wheel input source, read from SDL's own virtual wheel: calibrated positions, errors, unplug."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from types import SimpleNamespace

import numpy as np
import pytest

from hcsf.rig.inputs import human_action
from hcsf.rig.wheel import (
    Device,
    WheelError,
    WheelInput,
    calibrated,
    choose,
    pedal_of,
    scaled,
    steer_of,
)
from hcsf.sim.controls import NEUTRAL
from hcsf.web.calibration import parse_calibration
from tests.rig.virtual_wheel import CALIBRATION, VirtualWheel

CAL = parse_calibration(CALIBRATION)
RELEASED, PRESSED = 32767, -32768  # the virtual pedals are inverted, as most pedals are


@pytest.fixture
def wheel() -> Iterator[VirtualWheel]:
    """An attached virtual wheel, wheel centred and pedals released."""
    w = VirtualWheel()
    w.set(0, RELEASED, RELEASED)
    yield w
    w.close()


def test_sdl_axis_scales_to_the_gamepad_range() -> None:
    assert scaled(-32768) == -1.0 and scaled(32767) == 1.0
    assert scaled(0) == pytest.approx(0.0, abs=2e-5)


def test_calibration_rules_are_the_drive_views() -> None:
    steer = CAL.steer  # left lock at -1: turning left (raw < 0) is +steer
    assert steer_of(-1.0, steer) == 1.0 and steer_of(1.0, steer) == -1.0
    assert steer_of(0.01, steer) == 0.0  # inside the dead zone
    assert steer_of(-0.51, steer) == pytest.approx((0.51 - 0.02) / 0.98)
    pedal = CAL.throttle  # inverted: +1 released, -1 pressed
    assert pedal_of(1.0, pedal) == -1.0 and pedal_of(-1.0, pedal) == 1.0
    assert pedal_of(0.95, pedal) == -1.0  # 2.5 % pressed: inside the 5 % dead zone
    assert pedal_of(0.0, pedal) == pytest.approx(2 * (0.5 - 0.05) / 0.95 - 1)
    assert list(calibrated([-1.0, -1.0, 1.0], CAL)) == [1.0, 1.0, -1.0]


def test_reads_the_virtual_wheel_calibrated(wheel: VirtualWheel) -> None:
    source = WheelInput(CAL)
    try:
        assert source.device.name == "Virtual Wheel" and source.device.wheel
        assert list(source.read()) == pytest.approx([0.0, -1.0, -1.0], abs=1e-4)
        wheel.set(-16384, PRESSED, RELEASED)  # half left, full throttle
        steer, throttle, brake = source.read()
        assert steer == pytest.approx((0.5 - 0.02) / 0.98, abs=1e-3)
        assert (throttle, brake) == (1.0, -1.0)
        wheel.set(32767, RELEASED, PRESSED)  # full right lock, full brake
        assert list(source.read()) == [-1.0, -1.0, 1.0]
    finally:
        source.close()


def test_the_rig_takes_the_increment_toward_the_wheel(wheel: VirtualWheel) -> None:
    source = WheelInput(CAL, "virtual")  # NAME: any case, part of the name
    try:
        wheel.set(-32768, PRESSED, RELEASED)
        state = SimpleNamespace(controls=NEUTRAL.copy())  # the car's controls, neutral
        action = human_action(source, state, 30.0)  # type: ignore[arg-type]  # the runner's call
        assert action[0] > 0 and action[1] > 0 and action[2] == 0.0
    finally:
        source.close()


def test_an_unplugged_wheel_holds_the_wheel_and_releases_the_throttle_until_it_is_back(
    wheel: VirtualWheel,
) -> None:
    source = WheelInput(CAL, retry_every=0.0)
    try:
        wheel.set(-16384, PRESSED, PRESSED)
        before = source.read()
        wheel.unplug()
        after = source.read()
        assert after[0] == before[0] and after[1] == -1.0 and after[2] == before[2]
        assert source.detached_reads == 1 and source.reopened == 0
        wheel.plug_in()  # the cable back in: the same name, a new SDL instance
        wheel.set(32767, RELEASED, RELEASED)
        assert list(source.read()) == [-1.0, -1.0, -1.0]  # right lock, pedals released
        assert source.reopened == 1 and source.detached_reads == 1 and source.reads == 3
    finally:
        source.close()


def test_a_missing_device_is_one_error_naming_the_devices_seen(wheel: VirtualWheel) -> None:
    with pytest.raises(WheelError) as info:
        WheelInput(CAL, "G29")
    assert str(info.value) == (
        "no input device named 'G29' is connected (devices seen: 'Virtual Wheel' (wheel))"
    )


def test_without_a_name_the_first_wheel_and_none_is_refused() -> None:
    pad, g29 = Device(0, "Xbox Controller", False), Device(1, "Logitech G29", True)
    assert choose([pad, g29], None) is g29
    assert choose([pad, g29], "xbox") is pad
    with pytest.raises(
        WheelError, match=r"no wheel is connected \(devices seen: 'Xbox Controller'\)"
    ):
        choose([pad], None)
    with pytest.raises(WheelError, match=r"devices seen: none"):
        choose([], None)


def test_a_calibration_naming_an_axis_the_device_lacks_is_refused(wheel) -> None:
    five = parse_calibration({**CALIBRATION, "brake": {**CALIBRATION["brake"], "axis": 5}})
    with pytest.raises(WheelError, match=r"has 3 axes; the calibration wants \{'brake': 5\}"):
        WheelInput(five)
    again = WheelInput(CAL)  # the device is free again after a refusal
    try:
        assert np.isfinite(again.read()).all()
    finally:
        again.close()


def test_without_sdl2_the_error_says_how_to_install_it(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "sdl2", None)  # as if the wheel extra were not installed
    with pytest.raises(WheelError, match=r"the wheel input needs SDL2 .*'hcsf-study\[wheel\]'"):
        WheelInput(CAL)

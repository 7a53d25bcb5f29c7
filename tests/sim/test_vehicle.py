"""Vehicle physics sanity: acceleration, top speed, braking, cornering, robustness."""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.sim.vehicle import GT3, ROADSTER, ParamTable, VehicleState, grip_limits, substep

DT = 1.0 / 120.0


def run(
    car, seconds: float, steer: float, throttle: float, brake: float, vx: float = 0.0, gear: int = 1
) -> tuple[VehicleState, list[float]]:
    p = ParamTable([car])
    st = VehicleState(1)
    st.vx[:], st.gear[:] = vx, gear
    speeds = []
    for _ in range(int(seconds / DT)):
        substep(st, p, np.full(1, steer), np.full(1, throttle), np.full(1, brake), DT)
        speeds.append(float(st.vx[0]))
    return st, speeds


def test_gt3_acceleration_and_top_speed() -> None:
    _, speeds = run(GT3, 60.0, 0.0, 1.0, 0.0)
    t100 = (np.argmax(np.asarray(speeds) >= 100 / 3.6) + 1) * DT
    assert 2.8 < t100 < 4.2  # GT3 cars do 0-100 km/h in about 3-4 s
    assert 260 < max(speeds) * 3.6 < 300  # and reach about 270-290 km/h


def test_roadster_is_slower_than_gt3() -> None:
    _, slow = run(ROADSTER, 60.0, 0.0, 1.0, 0.0)
    t100 = (np.argmax(np.asarray(slow) >= 100 / 3.6) + 1) * DT
    assert 5.0 < t100 < 8.0
    assert 190 < max(slow) * 3.6 < 235


def test_braking_from_200() -> None:
    _, speeds = run(GT3, 6.0, 0.0, 0.0, 1.0, vx=200 / 3.6, gear=5)
    v = np.asarray(speeds)
    distance = np.sum(v) * DT
    assert v[-1] < 0.2
    assert 70.0 < distance < 120.0


@pytest.mark.parametrize("car", [GT3, ROADSTER], ids=lambda c: c.name)
@pytest.mark.parametrize(("speed", "steer"), [(20.0, 0.3), (40.0, 0.1), (60.0, 0.2)])
def test_steady_cornering_within_the_tyre_limit(car, speed: float, steer: float) -> None:
    p = ParamTable([car])
    st = VehicleState(1)
    st.vx[:], st.gear[:] = speed, 4
    for _ in range(int(8 / DT)):
        error = speed - st.vx
        substep(
            st, p, np.full(1, steer), np.clip(0.5 * error, 0, 1), np.clip(-0.5 * error, 0, 1), DT
        )
    limit = grip_limits(car, st.vx)[0][0]
    assert 0.3 * limit < st.ay[0] <= 1.02 * limit
    # The car still points where it goes: no spin (small body slip angle).
    assert abs(st.vy[0] / st.vx[0]) < 0.2


@pytest.mark.parametrize(
    ("steer", "throttle", "brake", "vx"),
    [
        (0.0, 0.0, 0.0, 0.0),
        (1.0, 1.0, 0.0, 0.0),
        (-1.0, 0.0, 1.0, 0.0),
        (1.0, 1.0, 0.0, 80.0),
        (-1.0, 0.0, 1.0, 80.0),
        (1.0, 1.0, 1.0, 3.0),
    ],
)
def test_no_nan_from_rest_full_lock_or_top_speed(steer, throttle, brake, vx) -> None:
    st, _ = run(GT3, 10.0, steer, throttle, brake, vx=vx, gear=6 if vx > 50 else 1)
    for name in VehicleState.names:
        assert np.all(np.isfinite(getattr(st, name))), name
    assert st.vx[0] >= 0.0 and st.vx[0] < 90.0


def test_batch_rows_are_independent() -> None:
    p = ParamTable([GT3, ROADSTER, GT3])
    st = VehicleState(3)
    steer, throttle = np.array([0.2, 0.0, 0.2]), np.array([1.0, 1.0, 1.0])
    for _ in range(240):
        substep(st, p, steer, throttle, np.zeros(3), DT)
    assert st.x[0] == st.x[2] and st.y[0] == st.y[2]
    single, _ = run(GT3, 2.0, 0.2, 1.0, 0.0)
    assert st.x[0] == pytest.approx(single.x[0]) and st.y[0] == pytest.approx(single.y[0])

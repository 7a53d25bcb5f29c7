"""The session clocks: a drift-free fixed-rate wall clock that counts late ticks, a virtual one."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from hcsf.study.clock import PacedClock, VirtualClock, WallClock, clock_for


class ManualTime:
    """A monotonic clock moved by hand; ``sleep`` oversleeps by ``overshoot`` (as an OS does)."""

    def __init__(self, overshoot: float = 0.0) -> None:
        self.now, self.overshoot, self.slept = 100.0, overshoot, 0

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.slept += 1
        self.now += seconds + self.overshoot


def test_tick_k_is_due_at_t0_plus_k_periods_and_sleep_errors_never_accumulate():
    t = ManualTime(overshoot=0.004)  # every sleep ends 4 ms late
    clock = WallClock(30, now=t, sleep=t.sleep)
    clock.start()
    for k in range(300):
        clock.wait(k)
        t.now += 0.010  # the tick's work
    # tick 299 is due at t0 + 299/30 and started 4 ms after it: no drift over 10 s
    assert clock.due(299) == pytest.approx(100.0 + 299 / 30)
    assert clock.lateness[1:] == pytest.approx(np.full(299, 0.004))
    assert clock.late_ticks == 0


def test_a_slow_tick_makes_the_next_ones_late_counted_and_none_skipped():
    t = ManualTime()
    clock = WallClock(30, now=t, sleep=t.sleep)
    clock.start()
    for k in range(60):
        clock.wait(k)
        if k == 10:
            t.now += 0.200  # a 200 ms hiccup: six periods
    assert len(clock.lateness) == 60  # every tick ran
    late = clock.lateness
    # tick 11 starts 200 - 33.3 ms late, then the clock catches up one period per tick
    assert late[11] == pytest.approx(0.2 - 1 / 30)
    assert late[11:16] == pytest.approx([5 / 30, 4 / 30, 3 / 30, 2 / 30, 1 / 30])
    assert clock.late_ticks == 4  # more than a period late: ticks 11-14 (15 is one period)
    assert late[16:] == pytest.approx(np.zeros(44))  # back on the original schedule


def test_hold_after_a_pause_makes_the_next_tick_due_now_not_late():
    t = ManualTime()
    clock = WallClock(30, now=t, sleep=t.sleep)
    clock.start()
    for k in range(10):
        clock.wait(k)
    t.now += 5.0  # paused for five seconds
    clock.hold(10)
    assert clock.wait(10) == 0.0
    assert clock.late_ticks == 0
    assert clock.due(11) == pytest.approx(t.now + 1 / 30)


def test_hold_never_moves_a_tick_earlier_than_its_schedule():
    t = ManualTime()
    clock = WallClock(30, now=t, sleep=t.sleep)
    clock.start()
    clock.hold(5)  # tick 5 is not due yet: nothing changes
    assert clock.due(5) == pytest.approx(100.0 + 5 / 30)


def test_a_real_two_second_run_counts_the_ticks_a_stall_made_late():
    clock = WallClock(30)
    clock.start()
    started = time.monotonic()
    for k in range(60):
        clock.wait(k)
        if k == 20:
            time.sleep(0.25)  # a stall of 7.5 periods
    elapsed = time.monotonic() - started
    assert len(clock.lateness) == 60
    assert clock.late_ticks >= 5  # ticks 21-26 at least started over a period late
    assert elapsed >= 59 / 30  # never ahead of the schedule
    assert (clock.lateness >= 0).all()


def test_the_countdown_waits_its_seconds_on_the_wall_clock_and_stops_on_abort():
    t = ManualTime()
    stop = threading.Event()
    seen: list[float] = []

    class Stop(threading.Event):
        def wait(self, timeout=None):  # the countdown waits on the abort flag
            t.now += timeout
            return False

    clock = WallClock(30, now=t, sleep=t.sleep)
    assert clock.countdown(3.0, seen.append, Stop()) == pytest.approx(3.0)
    assert [round(s) for s in seen] == [3, 2, 1]
    stop.set()
    assert clock.countdown(3.0, seen.append, stop) == 0.0


def test_a_paced_clock_never_sleeps_and_follows_a_rig_that_runs_fast():
    t = ManualTime()
    clock = PacedClock(25, now=t, sleep=t.sleep)
    clock.start()
    for k in range(100):
        clock.wait(k)  # the tick starts as soon as the rig's observe returned its state
        t.now += 0.0399  # the rig's states come 0.1 ms early each period
    assert t.slept == 0 and clock.late_ticks == 0
    assert clock.lateness == pytest.approx(np.zeros(100))
    assert clock.due(99) == pytest.approx(100.0 + 99 * 0.0399)  # the schedule follows the rig


def test_a_paced_clock_counts_a_rig_that_falls_behind_as_late():
    t = ManualTime()
    clock = PacedClock(25, now=t, sleep=t.sleep)
    clock.start()
    for k in range(20):
        clock.wait(k)
        t.now += 0.040 if k != 5 else 0.140  # one state 100 ms late: 2.5 periods
    late = clock.lateness
    assert late[6] == pytest.approx(0.100) and late[19] == pytest.approx(0.100)
    assert clock.late_ticks == 14 and t.slept == 0  # a rig that came back slower stays late


def test_the_live_clock_is_paced_by_a_rig_that_says_so():
    class Paced:
        paces_ticks = True

    assert type(clock_for(Paced(), 25)) is PacedClock
    assert type(clock_for(object(), 30)) is WallClock


def test_the_virtual_clock_never_waits():
    clock = VirtualClock(30)
    clock.start()
    started = time.perf_counter()
    assert all(clock.wait(k) == 0.0 for k in range(100_000))
    assert clock.countdown(10.0, lambda _: None, threading.Event()) == 0.0
    assert time.perf_counter() - started < 5.0
    assert clock.virtual and not WallClock(30).virtual
    assert clock.late_ticks == 0 and clock.lateness.size == 100_000

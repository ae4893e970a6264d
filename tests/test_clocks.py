"""Tick sources: virtual time advances the plant per tick; the wall clock uses absolute deadlines."""

import time

from hil.rig import VirtualClock, WallClock


def test_virtual_clock_advances_once_per_tick_after_the_first():
    calls = []
    clock = VirtualClock(1e-3, lambda: calls.append(1))
    clock.start()
    ticks = [clock.wait() for _ in range(5)]
    assert ticks == [0, 1, 2, 3, 4] and len(calls) == 4


def test_wall_clock_never_runs_ahead_of_its_absolute_deadlines():
    calls = []
    clock = WallClock(2e-3, lambda: calls.append(time.perf_counter()))
    clock.start()
    t0 = time.perf_counter()
    for _ in range(26):
        k = clock.wait()
    # a lower bound only (deadlines are absolute, so 25 periods must have passed); an upper bound
    # would be a timing test, which belongs to benchmarks on a shared machine
    assert time.perf_counter() - t0 >= 25 * 2e-3 - 1e-6
    assert k >= 25 and len(calls) == k  # physics advanced once per elapsed tick, skipped or not


def test_wall_clock_skips_missed_ticks_and_keeps_the_physics_in_real_time():
    calls = []
    clock = WallClock(2e-3, lambda: calls.append(1))
    clock.start()
    clock.wait()
    clock.wait()
    time.sleep(0.011)  # a stall of more than five periods
    k = clock.wait()
    assert k >= 6 and clock.skipped >= 4  # the missed deadlines were dropped, not run late
    assert len(calls) == k
    # lateness counts from the deadline the clock woke for, not from the first missed one (>= 9 ms
    # after the 11 ms stall); 8 ms leaves room for this shared VM's scheduling noise
    assert 0 <= clock.lateness_ns < 8e6

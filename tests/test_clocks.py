"""Tick sources: virtual time advances the plant per tick; the wall clock uses absolute deadlines."""

import json

import pytest
import time
from pathlib import Path

from click.testing import CliRunner

from hil.cli.main import main
from hil.loop.realtime import rt_budget_warning
from hil.rig.interface import VirtualClock, WallClock
from tests.conftest import PROFILES


def test_virtual_clock_advances_once_per_tick_after_the_first():
    calls = []
    clock = VirtualClock(1e-3, lambda: calls.append(1))
    clock.start()
    ticks = [clock.wait() for _ in range(5)]
    assert ticks == [0, 1, 2, 3, 4] and len(calls) == 4


@pytest.mark.realtime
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


@pytest.mark.realtime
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


@pytest.mark.realtime
def test_wall_clock_runs_the_pre_deadline_pass_before_it_wakes():
    # per tick: the plant's physics first (before the sleep, right after the previous write),
    # then the warm pass in the spin window, then the wake at the deadline
    events = []
    # a 1 ms spin window: without SCHED_FIFO a sleep here often overshoots by 100-200 us, which
    # would leave less than half of the default 200 us window (the pass is then skipped)
    clock = WallClock(2e-3, lambda: events.append(("advance", time.perf_counter_ns())), 1e-3)
    clock.pre_deadline = lambda: events.append(("pass", time.perf_counter_ns()))
    clock.start()
    clock.wait()
    with_pass = 0
    for _ in range(50):
        events.clear()
        clock.wait()
        kinds = [what for what, _ in events]
        times = [t for _, t in events]
        assert kinds[0] == "advance" and kinds.count("pass") <= 1
        assert times == sorted(times) and times[-1] <= clock.wake_ns
        with_pass += "pass" in kinds
    # ticks have the window (a sleep that overslept half the spin window skips the pass): the
    # failure this guards against, a pass that never runs before the deadline, is 0 of 50;
    # 23 of 50 were measured with the test suite loading both cores of this shared VM
    assert with_pass >= 10


def test_a_spin_beyond_the_kernels_real_time_budget_is_named():
    # the default budget (950000 of 1000000 us): 200 us of spin per 1 ms tick is fine
    assert rt_budget_warning(200, 1e-3, 950000, 1000000) is None
    msg = rt_budget_warning(1000, 1e-3, 950000, 1000000)
    assert "spin_us = 1000" in msg and "95%" in msg and "~50 ms" in msg
    assert "sched_rt_runtime_us = -1" in msg
    assert rt_budget_warning(920, 1e-3, 950000, 1000000) is not None  # leaves no room to compute
    assert rt_budget_warning(1000, 1e-3, -1, 1000000) is None  # no limit


@pytest.mark.realtime
def test_a_realtime_run_reports_the_throttling_its_spin_would_meet(tmp_path):
    rig = tmp_path / "spin.toml"
    text = (PROFILES / "rigs" / "simulated.toml").read_text()
    # the throttled loop stalls ~50 ms a second: this test is about the warning, so the stall
    # limit (which stops such a run, tests/test_safety.py) is raised above what it stalls
    rig.write_text(
        text.replace("rate_hz = 1000.0", "rate_hz = 1000.0\n\n[loop.realtime]\nspin_us = 1000", 1)
        + "\n[safety]\nmax_stall_ms = 500\n"
    )
    res = CliRunner().invoke(
        main, ["bench", "realtime", "--duration", "1", "--rig", str(rig), "--json"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.output.strip().splitlines()[-1])
    runtime = int(Path("/proc/sys/kernel/sched_rt_runtime_us").read_text())
    named = any("sched_rt_runtime_us" in w for w in out["warnings"])
    # SCHED_FIFO granted and a limited budget: the warning; no limit or no FIFO: none
    assert named == (out["fifo"] and runtime >= 0)


class _SkippingClock:
    """A wall clock stand-in that skips the ticks it is told to: every tick of the run is
    either processed or counted as skipped (the recorded rows are n - skipped)."""

    realtime = True

    def __init__(self, period, advance, skip):
        self.period = period
        self._advance = advance
        self.skip = set(skip)
        self.pre_deadline = None
        self.tick = -1
        self.lateness_ns = 0
        self.wake_ns = 0
        self.skipped = 0

    def start(self):
        self.tick = -1

    def wait(self):
        import time as _time

        step = 1
        if self.tick >= 0:
            self._advance()
        while self.tick + step in self.skip:
            self._advance()
            step += 1
        self.skipped += step - 1
        self.tick += step
        self.wake_ns = _time.perf_counter_ns()
        return self.tick


@pytest.mark.parametrize("skip", [{3}, {10, 11}, {1}, {48}, {49}, {49, 50}])
def test_the_run_counts_every_skipped_tick_of_its_range(sim_rig, skip):
    """The last wait of a run may skip ticks inside its range (it returns a tick beyond the
    end): those count as skipped too, and a skip before the run's first tick does not (a
    wall-clock run under load once logged one row fewer than its ticks minus its skips)."""
    from drivers.simulated import SimulatedRig
    from hil.profiles.loader import at_rest
    from hil.loop.fused_loop import FusedLoop
    from hil.loop.safety import SafetyMonitor
    from hil.loop.scheduler import Scheduler
    from hil.record import layout as R

    from .conftest import RowKeeper

    spec = sim_rig.spec.model_copy(
        update={"zeroing": sim_rig.spec.zeroing.model_copy(update={"duration_s": 0.0})}
    )
    rig = SimulatedRig(spec, at_rest(), 1)
    rig.tick_source = _SkippingClock(rig.period, rig._advance, skip)
    keep = RowKeeper()
    stream = R.RecordStream([keep], block_rows=7)
    sched = Scheduler(rig, FusedLoop(spec), stream, 50, SafetyMonitor(spec))
    sched.run()
    stream.close()
    rows = len(keep.array())
    in_range = len({t for t in skip if t < 50})
    assert rows == 50 - in_range
    assert sched.timing.summary()["skipped_ticks"] == in_range

"""The scheduler: the only owner of the loop. Thin layer around the pure :class:`FusedLoop`.

Before the loop, with the rig armed (outputs at zero), the offsets are zeroed by averaging
``zeroing_ticks`` samples at rest (3.2.2, 4.2). Per tick: wait for the rig's tick source, read
the raw sample, compute, check the safety limits (:mod:`hil.safety`), write the torque
commands, push the record row to the stream, and count lateness, compute time and overruns.
Any exception (a driver fault, NaN guard, Ctrl-C/SIGTERM), a safety limit or too many overruns
in a row drives the outputs to zero at once, without writing that tick's command; then the
stream is flushed so no recorded tick is lost, and the caller closes the consumers (the log is
always finished properly).
"""

from __future__ import annotations

import copy
import math
import time

import numpy as np

from hil import records as R
from hil.rig import RawSample, Rig, RigState
from hil.sensing import OffsetZeroing


def acquire_at_rest(rig: Rig, n: int, sink, sample: RawSample | None = None) -> None:
    """Read ``n`` ticks from an armed rig (outputs held at zero), handing each sample to ``sink``.

    Used for offset zeroing and noise identification; the caller arms the rig and handles faults.
    """
    if rig.state is not RigState.ARMED:
        raise RuntimeError(f"acquire_at_rest needs an armed rig, not {rig.state.value}")
    sample = sample or RawSample()
    wait, read = rig.tick_source.wait, rig.read
    for _ in range(n):
        wait()
        read(sample)
        rig.write(0.0, 0.0)
        sink(sample)


class LoopFault(RuntimeError):
    """The loop stopped before its last tick; ``reason`` is the one-line explanation."""

    def __init__(self, reason: str, tick: int) -> None:
        super().__init__(f"run stopped at tick {tick}: {reason}")
        self.reason = reason
        self.tick = tick

    def __reduce__(self):  # picklable, so a worker process (or a Dask/Ray worker) can return it
        return (type(self), (self.reason, self.tick))


class TimingStats:
    """Per-tick lateness and compute time (preallocated), and the overrun count.

    An overrun is a tick whose command was written after the next tick was due (lateness +
    compute > period) or a tick the clock skipped. ``summary()`` gives p50/p99/p99.9/max in us.
    """

    def __init__(self, n_ticks: int, period: float) -> None:
        self.lateness_ns = np.zeros(n_ticks, dtype=np.int64)
        self.compute_ns = np.zeros(n_ticks, dtype=np.int64)
        self.n = 0
        self.period_ns = int(round(period * 1e9))
        self.overruns = 0
        self.skipped = 0

    def summary(self) -> dict:
        n = max(self.n, 1)
        lat = self.lateness_ns[:self.n] / 1e3
        comp = self.compute_ns[:self.n] / 1e3
        out = {"ticks_timed": self.n, "overruns": self.overruns, "skipped_ticks": self.skipped,
               "overruns_per_1e4": 1e4 * self.overruns / n}
        for name, x in (("lateness", lat), ("compute", comp)):
            if x.size:
                p50, p99, p999 = np.percentile(x, [50, 99, 99.9])
                out |= {f"{name}_p50_us": float(p50), f"{name}_p99_us": float(p99),
                        f"{name}_p99_9_us": float(p999), f"{name}_max_us": float(x.max())}
        return out


class Scheduler:
    def __init__(self, rig: Rig, loop, stream: R.RecordStream, n_ticks: int,
                 zeroing: OffsetZeroing | None = None, safety=None,
                 max_consecutive_overruns: int = 5, clock_anchor: np.ndarray | None = None) -> None:
        """``clock_anchor``: a one-element array set to the wall-clock time (Unix s) of tick 0
        when the rig is armed (the recorder logs it)."""
        self.rig = rig
        self.loop = loop
        self.stream = stream
        self.n_ticks = n_ticks
        self.zeroing = zeroing
        self.safety = safety
        self.max_overruns = max_consecutive_overruns
        self.clock_anchor = clock_anchor
        self.ticks_done = 0
        self.wall_s = 0.0
        self.fault: LoopFault | None = None
        self.timing = TimingStats(n_ticks, rig.tick_source.period)

    def run(self) -> None:
        """Run until tick ``n_ticks``; raises :class:`LoopFault` after the safe state on any
        failure: an exception (driver, NaN guard, Ctrl-C / SIGTERM), a safety limit, or
        ``max_consecutive_overruns`` overruns in a row."""
        rig, loop, stream = self.rig, self.loop, self.stream
        sample = RawSample()
        row = np.full(R.N_FIELDS, math.nan)
        truth = rig.ground_truth
        tr, lat_col, comp_col = R.TRUTH0, R.LATENESS, R.COMPUTE
        cmd_az, cmd_el = R.INDEX["az_command_v"], R.INDEX["el_command_v"]
        clock = rig.tick_source
        wait, read, step, write, push = clock.wait, rig.read, loop.step, rig.write, stream.push
        check = self.safety.check if self.safety is not None else None
        timing = self.timing
        lat_a, comp_a = timing.lateness_ns, timing.compute_ns
        period_ns = timing.period_ns
        wall = hasattr(clock, "wake_ns")
        now = time.perf_counter_ns
        n, k, k0, i, run_of_overruns = self.n_ticks, 0, -1, 0, 0
        t0 = time.perf_counter()
        if wall:  # load the loop's compiled kernels now, not in the first paced tick
            copy.deepcopy(loop).step(RawSample(), np.zeros(R.N_FIELDS))
        try:
            rig.arm()
            if self.clock_anchor is not None:
                self.clock_anchor[0] = time.time()
            if self.zeroing is not None:
                acquire_at_rest(rig, self.zeroing.n_samples, self.zeroing.add, sample)
                loop.sensing.set_offsets(*self.zeroing.result())
            rig.activate()
            skipped0 = clock.skipped
            k0 = -1
            while True:
                k = wait()
                if k0 < 0:
                    k0 = k  # zeroing used the clock's first ticks
                if k - k0 >= n:
                    break
                woke = clock.wake_ns if wall else now()
                late = clock.lateness_ns
                read(sample)
                step(sample, row)
                if check is not None:
                    reason = check(sample, row)
                    if reason is not None:  # keep the tick that tripped it; write nothing
                        row[cmd_az] = row[cmd_el] = 0.0
                        row[lat_col] = clock.lateness_ns * 1e-3
                        push(row)
                        raise SafetyStop(reason)
                v_az, v_el = loop.volts_az, loop.volts_el
                if v_az != v_az or v_el != v_el:  # NaN guard: never write a NaN command
                    raise FloatingPointError("NaN torque command")
                write(v_az, v_el)
                if truth is not None:
                    a, r = truth.angle, truth.rate
                    row[tr] = a[0]
                    row[tr + 1] = a[1]
                    row[tr + 2] = r[0]
                    row[tr + 3] = r[1]
                comp = now() - woke
                lat_a[i] = late
                comp_a[i] = comp
                i += 1
                row[lat_col] = late * 1e-3
                row[comp_col] = comp * 1e-3
                push(row)
                skipped = clock.skipped - skipped0
                if wall and (late + comp > period_ns or skipped):  # virtual time has no deadline
                    timing.overruns += 1 + skipped
                    timing.skipped += skipped
                    skipped0 = clock.skipped
                    run_of_overruns += 1
                    if run_of_overruns >= self.max_overruns:
                        raise SafetyStop(f"{run_of_overruns} consecutive overruns "
                                         f"(loop.max_consecutive_overruns = {self.max_overruns})")
                else:
                    run_of_overruns = 0
            self.ticks_done = n
        except BaseException as exc:  # noqa: BLE001 - any failure ends in the safe state
            rig.safe()
            self.ticks_done = max(0, k - k0) if k0 >= 0 else 0
            k = self.ticks_done
            if isinstance(exc, KeyboardInterrupt):
                reason = "interrupted by the operator (SIGINT/SIGTERM)"
            elif isinstance(exc, SafetyStop):
                reason = str(exc)
            else:
                reason = f"{type(exc).__name__}: {exc}"
            self.fault = LoopFault(reason, k)
            raise self.fault from exc
        finally:
            timing.n = i
            self.wall_s = time.perf_counter() - t0
            rig.safe()
            stream.flush()


class SafetyStop(RuntimeError):
    """A safety limit or the overrun policy stopped the loop (hil.safety)."""

"""The scheduler: the only owner of the loop. Thin layer around the pure :class:`FusedLoop`.

Before the loop, with the rig armed (outputs at zero), the offsets are zeroed by averaging
``zeroing_ticks`` samples at rest (3.2.2, 4.2). Per tick: wait for the rig's tick source, read
the raw sample, compute, write the torque commands, push the record row to the stream. Any exception (a driver fault, NaN guard, Ctrl-C)
drives the outputs to zero at once; then the stream is flushed so no recorded tick is lost, and
the caller closes the consumers (the log is always finished properly).
"""

from __future__ import annotations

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


class Scheduler:
    def __init__(self, rig: Rig, loop, stream: R.RecordStream, n_ticks: int,
                 zeroing: OffsetZeroing | None = None) -> None:
        self.rig = rig
        self.loop = loop
        self.stream = stream
        self.n_ticks = n_ticks
        self.zeroing = zeroing
        self.ticks_done = 0
        self.wall_s = 0.0
        self.fault: LoopFault | None = None

    def run(self) -> None:
        """Run ``n_ticks`` ticks; raises :class:`LoopFault` after the safe state on any failure."""
        rig, loop, stream = self.rig, self.loop, self.stream
        sample = RawSample()
        row = np.full(R.N_FIELDS, math.nan)
        truth = rig.ground_truth
        tr = R.TRUTH0
        clock = rig.tick_source
        wait, read, step, write, push = clock.wait, rig.read, loop.step, rig.write, stream.push
        k = 0
        t0 = time.perf_counter()
        try:
            rig.arm()
            if self.zeroing is not None:
                acquire_at_rest(rig, self.zeroing.n_samples, self.zeroing.add, sample)
                loop.sensing.set_offsets(*self.zeroing.result())
            rig.activate()
            for k in range(self.n_ticks):
                wait()
                read(sample)
                step(sample, row)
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
                push(row)
            self.ticks_done = self.n_ticks
        except BaseException as exc:  # noqa: BLE001 - any failure ends in the safe state
            rig.safe()
            self.ticks_done = k
            reason = "interrupted by the operator" if isinstance(exc, KeyboardInterrupt) else (
                f"{type(exc).__name__}: {exc}")
            self.fault = LoopFault(reason, k)
            raise self.fault from exc
        finally:
            self.wall_s = time.perf_counter() - t0
            rig.safe()
            stream.flush()

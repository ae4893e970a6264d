"""The scheduler: the only owner of the loop. Thin layer around the pure :class:`FusedLoop`.

Before the loop, with the rig armed (outputs at zero), the offsets are zeroed by averaging
``zeroing_ticks`` samples at rest (3.2.2, 4.2). Per tick: wait for the rig's tick source, read
the raw sample, compute, check the safety limits (:mod:`hil.loop.safety`), write the torque
commands, push the record row to the stream, and count lateness, compute time (wake to after
the push: all the loop thread does for the tick) and overruns; the tick's timing goes to its
own channel (``push_timing``), so the tick rows of the same seed are identical.
Any exception (a driver fault, NaN guard), the operator's stop flag (SIGINT/SIGTERM/SIGHUP set
it, :mod:`hil.rig.stop`; read after every wait), a safety limit, a stall longer than
``safety.max_stall_ms`` or too many overruns in a row drives the outputs to zero at once,
without writing that tick's command; the zeroing write is logged as a last row (status
``SAFE_STATE``), the stream is flushed so no recorded tick is lost, and the caller closes the
consumers (the log is always finished properly). A stop requested before arming arms nothing.
"""

from __future__ import annotations

import copy
import math
import time

import numpy as np

from hil.errors import LoopFault
from hil.record import layout as R
from hil.rig import stop as hil_stop
from hil.rig.interface import RawSample, Rig, RigState, Status
from hil.estimation.sensing import OffsetZeroing
from hil.loop.batch import NAN_COMMAND, TickBatches


def acquire_at_rest(rig: Rig, n: int, sink, sample: RawSample | None = None, stop=None) -> None:
    """Read ``n`` ticks from an armed rig (outputs held at zero), handing each sample to ``sink``.

    Used for offset zeroing and noise identification; the caller arms the rig and handles faults.
    ``stop``: the stop flag (:func:`hil.rig.stop.cell`), checked every tick (:class:`OperatorStop`).
    """
    if rig.state is not RigState.ARMED:
        raise RuntimeError(f"acquire_at_rest needs an armed rig, not {rig.state.value}")
    sample = sample or RawSample()
    stop = stop if stop is not None else hil_stop.cell()
    wait, read = rig.tick_source.wait, rig.read
    for _ in range(n):
        wait()
        if stop[0]:
            raise OperatorStop(stop[0])
        read(sample)
        rig.write(0.0, 0.0)
        sink(sample)


SAFE_STATE = int(Status.SAFE_STATE)
_SAFE_ZERO = tuple(R.INDEX[f] for f in ("az_command_v", "el_command_v", "az_torque", "el_torque"))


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
        lat = self.lateness_ns[: self.n] / 1e3
        comp = self.compute_ns[: self.n] / 1e3
        out = {
            "ticks_timed": self.n,
            "overruns": self.overruns,
            "skipped_ticks": self.skipped,
            "overruns_per_1e4": 1e4 * self.overruns / n,
        }
        for name, x in (("lateness", lat), ("compute", comp)):
            if x.size:
                p50, p99, p999 = np.percentile(x, [50, 99, 99.9])
                out |= {
                    f"{name}_p50_us": float(p50),
                    f"{name}_p99_us": float(p99),
                    f"{name}_p99_9_us": float(p999),
                    f"{name}_max_us": float(x.max()),
                }
        return out


class Scheduler:
    def __init__(
        self,
        rig: Rig,
        loop,
        stream: R.RecordStream,
        n_ticks: int,
        safety,
        zeroing: OffsetZeroing | None = None,
        clock_anchor: np.ndarray | None = None,
        stop=None,
        warm_before_deadline: bool = False,
        batch: bool = False,
    ) -> None:
        """``safety``: the :class:`hil.loop.safety.SafetyMonitor` checked every tick (required: no
        procedure drives a rig without one); its rig file's limits are the scheduler's too:
        ``max_consecutive_overruns`` (``loop.``) and ``max_stall_s`` (``safety.max_stall_ms``, or
        ``[safety.identification]``'s: on the wall clock, the longest a single tick may be
        late, skipped or computing before the run stops safely).
        ``clock_anchor``: a one-element array set to the wall-clock time (Unix s) of tick 0
        when the rig is armed (the recorder logs it). ``stop``: the operator stop flag
        (default :func:`hil.rig.stop.cell`), read before arming and every tick.
        ``warm_before_deadline``: on a clock that spins before its deadlines, run the tick's
        code on shadow copies at the start of each spin window (:meth:`shadow_pass`).
        ``batch``: in virtual time, on a rig with a :class:`hil.rig.interface.BatchSource`,
        step blocks of ticks in one compiled call (:mod:`hil.loop.batch`; the same rows as tick
        by tick); ``batch_note`` says why a run on such a rig runs tick by tick (a controller
        with no compiled step)."""
        if safety is None:
            raise TypeError(
                "Scheduler needs a SafetyMonitor: no procedure drives a rig without one"
            )
        self.rig = rig
        self.loop = loop
        self.stream = stream
        self.n_ticks = n_ticks
        self.zeroing = zeroing
        self.safety = safety
        self.max_overruns = safety.max_consecutive_overruns
        self.max_stall_ns = int(safety.max_stall_s * 1e9)
        self.warm_before_deadline = warm_before_deadline
        self.clock_anchor = clock_anchor
        self.stop = stop if stop is not None else hil_stop.cell()
        self.ticks_done = 0
        self.first_tick_s = math.nan
        """The run time of the first control tick (its row's ``t``): later than the end of zeroing
        when the wall clock skipped ticks in between (a loaded machine)."""
        self.wall_s = 0.0
        self.armed = False
        self.fault: LoopFault | None = None
        self.timing = TimingStats(n_ticks, rig.tick_source.period)
        self.batches: TickBatches | None = None
        self.batch_note = ""
        if batch:
            self._batches_for(rig, loop, safety)

    def _batches_for(self, rig: Rig, loop, safety) -> None:
        source_of = getattr(rig, "batch_source", None)
        source = source_of() if source_of is not None and not rig.tick_source.realtime else None
        if source is None:
            return  # hardware, a serial card, the wall clock: tick by tick, as they must
        if not loop.use_compiled():
            self.batch_note = (
                f"controller {loop.controller!r} declares no compiled step: it runs tick by tick"
            )
        else:
            self.batches = TickBatches(source, loop, safety)

    def warm(self) -> None:
        """Load every compiled kernel on the tick's path (sensing, filters, controller, safety)
        now, on copies, so the first paced tick runs warm code."""
        self.shadow_pass(RawSample(self.loop.per_tick))()

    def shadow_pass(self, sample: RawSample):
        """A callable that steps deep copies of the loop and the safety monitor on ``sample``
        (the last one read) into a row of their own: the tick's code and data, touched just
        before the deadline so the tick finds them in the cache. Nothing it does reaches the
        rig, the log or the real loop's state; the read overwrites the sample's status it sets.
        """
        loop, safety = copy.deepcopy(self.loop), copy.deepcopy(self.safety)
        row = np.zeros(R.N_FIELDS)
        step, check = loop.step, safety.check

        def run_shadow() -> None:
            step(sample, row)
            check(sample, row)

        return run_shadow

    def run(self) -> None:
        """Run until tick ``n_ticks``; raises :class:`LoopFault` after the safe state on any
        failure: an exception (driver, NaN guard), an operator stop (SIGINT/SIGTERM flag), a
        safety limit, a stall or ``max_consecutive_overruns`` overruns in a row. A stop request
        seen before the rig is armed raises :class:`hil.rig.stop.StopRequested` instead."""
        rig, clock = self.rig, self.rig.tick_source
        sample = RawSample(self.loop.per_tick)
        row = np.full(R.N_FIELDS, math.nan)
        self._at = (0, -1, True)  # the loop's (tick, first tick, row logged) when it stopped
        t0 = time.perf_counter()
        if clock.realtime or self.batches is None:  # a block's kernels load at its first call
            self.warm()
        if self.stop[0]:
            raise hil_stop.StopRequested(self.stop[0], "before the rig was armed")
        try:
            self._arm(sample)
            self._ticks(sample, row)
            self.ticks_done = self.n_ticks
        except BaseException as exc:  # noqa: BLE001 - any failure ends in the safe state
            rig.safe()
            k, k0, sent = self._at
            self.ticks_done = max(0, k - k0) if k0 >= 0 else 0
            self._push_safe_row(row, sent, clock.period)
            self.fault = LoopFault(_reason(exc), self.ticks_done, self._by_operator(exc))
            raise self.fault from exc
        finally:
            clock.pre_deadline = None
            self.wall_s = time.perf_counter() - t0
            rig.safe()
            self.stream.flush()

    def _arm(self, sample: RawSample) -> None:
        """Arm the rig, zero the sensors at rest, warm the deadline's shadow pass, activate."""
        rig, loop, clock = self.rig, self.loop, self.rig.tick_source
        rig.arm()
        self.armed = True
        if self.clock_anchor is not None:
            self.clock_anchor[0] = time.time()
        if self.zeroing is not None:
            if self.batches is not None:
                self._zero_in_blocks(sample)
            else:
                acquire_at_rest(rig, self.zeroing.n_samples, self.zeroing.add, sample, self.stop)
            loop.sensing.set_offsets(*self.zeroing.result())
        if clock.realtime and self.warm_before_deadline:  # copies of the zeroed loop
            clock.pre_deadline = self.shadow_pass(sample)
        rig.activate()

    def _zero_in_blocks(self, sample: RawSample) -> None:
        """:func:`acquire_at_rest` into the zeroing in compiled blocks (virtual time): its
        first tick (the clock's tick 0, read without advancing) on the tick path, then blocks,
        the stop flag read before each."""
        zeroing, batches, clock = self.zeroing, self.batches, self.rig.tick_source
        assert zeroing is not None and batches is not None
        acquire_at_rest(self.rig, 1, zeroing.add, sample, self.stop)
        while zeroing.count < zeroing.n_samples:
            if self.stop[0]:
                raise OperatorStop(self.stop[0])
            done = batches.rest(zeroing, zeroing.n_samples - zeroing.count)
            if done:
                clock.tick += done
            else:
                acquire_at_rest(self.rig, 1, zeroing.add, sample, self.stop)

    def _by_operator(self, exc: BaseException) -> bool:
        """A signal, Ctrl-C or the remote abort command stopped the run."""
        return isinstance(exc, (OperatorStop, KeyboardInterrupt)) or (
            isinstance(exc, SafetyStop) and float(self.safety.abort[0]) == 1.0
        )

    def _ticks(self, sample: RawSample, row: np.ndarray) -> None:
        """The loop itself: wait, stop flag, read, step, check, write, push, time (the life of
        a tick, docs/architecture.md); its locals bound once, nothing allocated per tick."""
        rig, loop, stream, clock = self.rig, self.loop, self.stream, self.rig.tick_source
        truth, tr, t_col = rig.ground_truth, R.TRUTH0, R.T
        trow = np.zeros(R.N_TIMING)  # the tick's timing row (its own channel)
        wait, read, step, write, push = clock.wait, rig.read, loop.step, rig.write, stream.push
        push_timing, check, stop = stream.push_timing, self.safety.check, self.stop
        timing = self.timing
        lat_a, comp_a, period_ns = timing.lateness_ns, timing.compute_ns, timing.period_ns
        max_stall, wall, now = self.max_stall_ns, clock.realtime, time.perf_counter_ns
        n, i, run_of_overruns, (k, k0) = self.n_ticks, 0, 0, self._start_ticks()
        sent = True  # the row holds nothing unlogged (after a tick's push, or none yet)
        skipped0, batches = clock.skipped, self.batches
        try:
            while True:
                if batches is not None and k0 >= 0 and k - k0 + 1 < n:
                    k, i, code = self._blocks(batches, k, k0, i, row)
                    if code:
                        sent = code < 0  # a stop: the row is the last logged tick's
                        self._trip(code, row)
                k = wait()
                if k0 < 0:
                    k0 = k  # zeroing used the clock's first ticks
                    skipped0 = clock.skipped  # a skip before the first tick is not the run's
                if stop[0]:
                    raise OperatorStop(stop[0])
                if k - k0 >= n:
                    self._count_last_skips(i)
                    break
                woke = clock.wake_ns if wall else now()
                late = clock.lateness_ns
                read(sample)
                step(sample, row)
                sent = False
                reason = check(sample, row)
                if reason is not None:  # keep the tick that tripped it; write nothing
                    raise SafetyStop(reason)
                v_az, v_el = loop.volts_az, loop.volts_el
                if v_az != v_az or v_el != v_el:  # NaN guard: never write a NaN command
                    raise FloatingPointError("NaN torque command")
                write(v_az, v_el)
                if truth is not None:
                    a, r = truth.angle, truth.rate
                    row[tr] = a[0]  # one by one: no tuple built on the tick's path
                    row[tr + 1] = a[1]
                    row[tr + 2] = r[0]
                    row[tr + 3] = r[1]
                push(row)
                sent = True
                comp = now() - woke  # everything this thread did for the tick, its push too
                lat_a[i] = late
                comp_a[i] = comp
                i += 1
                trow[0] = row[t_col]
                if i == 1:
                    self.first_tick_s = trow[0]
                trow[1] = late * 1e-3
                trow[2] = comp * 1e-3
                push_timing(trow)
                if wall:  # virtual time has no deadline
                    skipped = clock.skipped - skipped0
                    stall = late + skipped * period_ns
                    if stall > max_stall or comp > max_stall:
                        raise SafetyStop(_stall_reason(max(stall, comp), max_stall))
                    if late + comp > period_ns or skipped:
                        timing.overruns += 1 + skipped
                        timing.skipped += skipped
                        skipped0 = clock.skipped
                        run_of_overruns += 1
                        if run_of_overruns >= self.max_overruns:
                            raise SafetyStop(_overrun_reason(run_of_overruns, self.max_overruns))
                    else:
                        run_of_overruns = 0
        except BaseException:
            self._at = (k, k0, sent)
            raise
        finally:
            timing.n = i

    def _start_ticks(self) -> tuple[int, int]:
        """(k, k0): the clock's tick before the loop's first and the first's, or (0, -1) when
        the first ``wait`` says. After zeroing in blocks, the blocks take the first tick too."""
        clock = self.rig.tick_source
        if self.batches is not None and clock.tick >= 0:
            return clock.tick, clock.tick + 1
        return 0, -1

    def _count_last_skips(self, i: int) -> None:
        """The last wait skipped ticks in range (the wall clock): they are overruns too."""
        timing = self.timing
        if self.rig.tick_source.realtime and self.n_ticks - i > timing.skipped:
            timing.overruns += self.n_ticks - i - timing.skipped
            timing.skipped = self.n_ticks - i

    def _blocks(self, batches: TickBatches, k: int, k0: int, i: int, row: np.ndarray):
        """Compiled blocks from clock tick ``k`` (``i`` ticks done) until the run's last tick,
        a tick the blocks leave to the tick path (0 done), a trip or the stop flag (read before
        each block). Returns the new (k, i, code): ``row`` holds the last logged tick, or with
        a trip's code the tripped tick (:meth:`_tripped_row`, k that tick's); code -1: the stop
        flag was seen (k the tick it stopped before)."""
        n, stop = self.n_ticks, self.stop
        while k - k0 + 1 < n:
            if stop[0]:
                return k + 1, i, -1  # the tick it would run next, as the tick path's wait gives
            done, code = self._block(batches, n - (k - k0 + 1), i)
            k += done
            i += done
            if code:
                self._tripped_row(batches.rows, done, row)
                return k + 1, i, code
            if not done:
                break
            row[:] = batches.rows[done - 1]
        return k, i, 0

    def _block(self, batches: TickBatches, remaining: int, i: int) -> tuple[int, int]:
        """One compiled block of up to ``remaining`` ticks: its rows and timing rows pushed,
        the clock moved on. (ticks done, code), as :meth:`TickBatches.run`."""
        t0 = time.perf_counter_ns()
        done, code = batches.run(remaining)
        advanced = done + (1 if code else 0)
        if not advanced:
            return 0, 0
        clock = self.rig.tick_source
        clock.tick += advanced
        if done:
            rows = batches.rows[:done]
            if i == 0:
                self.first_tick_s = float(rows[0, R.T])
            self.stream.push_block(rows)
            comp = (time.perf_counter_ns() - t0) // advanced  # the block's time, per tick
            timing = self.timing
            timing.lateness_ns[i : i + done] = 0
            timing.compute_ns[i : i + done] = comp
            trows = np.zeros((done, R.N_TIMING))
            trows[:, 0] = rows[:, R.T]
            trows[:, 2] = comp * 1e-3
            self.stream.push_timing_block(trows)
        return done, code

    @staticmethod
    def _tripped_row(rows: np.ndarray, done: int, row: np.ndarray) -> None:
        """The tick path's row at a trip: that tick's fields, and the truth of the tick before
        (a tick that trips never reaches the truth's fields: they hold the last logged one)."""
        tr = slice(R.TRUTH0, R.TRUTH0 + len(R.TRUTH_FIELDS))
        truth = (rows[done - 1, tr] if done else row[tr]).copy()
        row[:] = rows[done]
        row[tr] = truth

    def _trip(self, code: int, row: np.ndarray) -> None:
        """Raise what the tick path raises where the blocks stopped: the operator's stop (code
        -1), or at the tick that stopped a block (its row) the safety monitor's reason, checked
        again in Python on the same row and state."""
        if code < 0:
            raise OperatorStop(self.stop[0])
        if code == NAN_COMMAND:
            raise FloatingPointError("NaN torque command")
        s = RawSample()
        s.t, s.status = float(row[R.T]), int(row[R.STATUS])
        s.accel_v[:] = row[R.ACCEL_V : R.ACCEL_V + s.accel_v.size]
        s.gyro_dps[:] = row[R.GYRO_DPS : R.GYRO_DPS + s.gyro_dps.size]
        reason = self.safety.check(s, row)
        raise SafetyStop(reason or f"safety limit (compiled check, code {code})")

    def _push_safe_row(self, row: np.ndarray, sent: bool, period: float) -> None:
        """Log the zeroing write as its own last row: at the tick that tripped (its signals kept,
        its command never written) or one period after the last logged tick; commands and
        torques 0, status ``SAFE_STATE``, so a reader of the log alone sees the safe state."""
        if row[R.T] != row[R.T]:
            return  # no tick was logged: the outputs were never anything but 0 V
        if sent:
            row[R.T] += period
        for col in _SAFE_ZERO:
            row[col] = 0.0
        row[R.STATUS] = float(int(row[R.STATUS]) | SAFE_STATE)
        try:
            self.stream.push(row)
        except R.LogWriteError:
            pass  # the log failed already: the fault says so


class SafetyStop(RuntimeError):
    """A safety limit or the overrun policy stopped the loop (hil.loop.safety)."""


class OperatorStop(SafetyStop):
    """The operator's stop flag (SIGINT/SIGTERM/SIGHUP, :mod:`hil.rig.stop`) was seen by the loop."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"stopped by the operator ({hil_stop.signal_name(int(signum))})")


def _reason(exc: BaseException) -> str:
    """The one line a fault is logged and reported with."""
    if isinstance(exc, (SafetyStop, R.LogWriteError)):
        return str(exc)
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted by the operator (KeyboardInterrupt)"
    return f"{type(exc).__name__}: {exc}"


def _stall_reason(stall_ns: float, max_stall_ns: float) -> str:
    return (
        f"the loop stalled {stall_ns / 1e6:.1f} ms in one tick "
        f"(safety.max_stall_ms = {max_stall_ns / 1e6:g})"
    )


def _overrun_reason(run: int, limit: int) -> str:
    return f"{run} consecutive overruns (loop.max_consecutive_overruns = {limit})"

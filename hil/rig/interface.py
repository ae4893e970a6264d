"""The rig interface: the one protocol that hardware adapters and the software plant both satisfy.

Lifecycle (ros2_control's hardware-interface states, ophyd's one-device-many-backends idea)::

    CONFIGURED --arm()--> ARMED (outputs at zero) --activate()--> ACTIVE
        ACTIVE/ARMED --safe()--> SAFE (outputs forced to zero) --close()--> CLOSED

Per tick the scheduler calls ``tick_source.wait()``, then ``read(sample)`` which fills a
preallocated :class:`RawSample` with *raw* signals (volts, deg/s, counts), then ``write(az_v, el_v)``
with the two torque commands in volts. The rig owns the clock (:class:`TickSource`): a virtual
clock for the software plant, the DAQ sample clock on the bench, the wall clock otherwise.

Nothing above this module knows which rig it talks to. A software plant may also offer
``ground_truth`` (the true inertial state the bench cannot see); hardware returns ``None``.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from hil.config.channels import AXES, N_ACCEL_CHANNELS, N_ENCODERS, N_GYROS  # noqa: F401 - re-exported


class RigState(enum.Enum):
    CONFIGURED = "configured"
    ARMED = "armed"
    ACTIVE = "active"
    SAFE = "safe"
    CLOSED = "closed"


class RigStateError(RuntimeError):
    """A lifecycle call made in a state that does not allow it."""


class Status(enum.IntFlag):
    """Status flags carried by every raw sample (bit set = condition present)."""

    ACCEL_SATURATED = 1 << 0
    GYRO_SATURATED = 1 << 1  # a gyro reading at its range (the software plant sets it)
    GYRO_STALE = 1 << 2
    ENCODER_STALE = 1 << 3
    ACQUISITION_LATE = 1 << 4
    OUTPUT_CLIPPED = 1 << 5  # the rig clipped the previous tick's command to its output limit
    ALPHA_X_INVALID = 1 << 6  # array angular acceleration about body x uses a saturated channel
    ALPHA_Y_INVALID = 1 << 7
    ALPHA_Z_INVALID = 1 << 8
    FRAME_ERROR = 1 << 9  # serial frames with a bad CRC (or garbage) arrived since the last tick
    SAFE_STATE = 1 << 10  # the log's row of the zeroing write on a safe stop (no sample read)


class RawSample:
    """One sample of raw rig signals, preallocated once and filled in place every tick.

    accel_v: 12 accelerometer voltages (V), in the channel order of the rig file.
    gyro_dps: 3 gyro rates (deg/s) about the elevation-body x, y, z axes.
    encoder_counts: azimuth and elevation relative angle (counts).
    t: sample time (s) on the rig's clock; tick: tick index; status: :class:`Status` bits.

    With ``per_tick`` > 1 (``estimator.rate_hz`` a multiple of the loop rate) the rig also
    fills the tick's earlier inertial samples, oldest first, one filter step apart:
    ``sub_accel_v`` (per_tick - 1, 12), ``sub_gyro_dps`` (per_tick - 1, 3) and their status bits
    ``sub_status``; the fields above are the last one, at the tick's time. The encoders are
    read once per tick.
    """

    __slots__ = (
        "t",
        "tick",
        "status",
        "accel_v",
        "gyro_dps",
        "encoder_counts",
        "per_tick",
        "sub_accel_v",
        "sub_gyro_dps",
        "sub_status",
    )

    def __init__(self, per_tick: int = 1) -> None:
        self.t = 0.0
        self.tick = 0
        self.status = 0
        self.accel_v = np.zeros(N_ACCEL_CHANNELS)
        self.gyro_dps = np.zeros(N_GYROS)
        self.encoder_counts = np.zeros(N_ENCODERS, dtype=np.int64)
        self.per_tick = per_tick
        self.sub_accel_v = np.zeros((per_tick - 1, N_ACCEL_CHANNELS))
        self.sub_gyro_dps = np.zeros((per_tick - 1, N_GYROS))
        self.sub_status = np.zeros(per_tick - 1, dtype=np.int64)


class GroundTruth:
    """True inertial state of the stabilized axes (software plant only), filled in place."""

    __slots__ = ("angle", "rate")

    def __init__(self) -> None:
        self.angle = np.zeros(2)  # rad, inertial angle about the az and el axes since start
        self.rate = np.zeros(2)  # rad/s, inertial rate about the az and el axes


@runtime_checkable
class TickSource(Protocol):
    """The clock that paces the loop. ``wait()`` returns when the next tick is due.

    After each ``wait``: ``lateness_ns`` how late it returned after the tick's deadline,
    ``wake_ns`` when (``time.perf_counter_ns``; 0 on a virtual clock), ``skipped`` the ticks
    dropped so far, ``tick`` the index returned. ``realtime``: whether ticks have deadlines on
    the wall clock (the scheduler counts overruns and stalls only then). ``pre_deadline``: a
    callable the scheduler may set, which a clock that spins before its deadlines runs once at
    the start of the spin window (None: nothing; clocks that block in hardware never run it).
    """

    period: float
    realtime: bool
    pre_deadline: Callable[[], None] | None
    lateness_ns: int
    wake_ns: int
    skipped: int
    tick: int

    def start(self) -> None: ...

    def wait(self) -> int:
        """Block until the next tick; return its index (0 for the first)."""
        ...


@runtime_checkable
class Rig(Protocol):
    """What every rig, hardware or simulated, offers the scheduler."""

    state: RigState
    tick_source: TickSource
    ground_truth: GroundTruth | None
    last_volts: tuple[float, float]  # the last command written (0 V after safe())

    def arm(self) -> None:
        """CONFIGURED -> ARMED: open I/O, outputs written to zero."""
        ...

    def activate(self) -> None:
        """ARMED -> ACTIVE: outputs follow ``write`` from now on."""
        ...

    def read(self, sample: RawSample) -> None:
        """Fill ``sample`` with the signals of the current tick."""
        ...

    def write(self, az_volts: float, el_volts: float) -> None:
        """Torque commands in volts (the drives are in torque mode)."""
        ...

    def safe(self) -> None:
        """Force both outputs to zero now; any state -> SAFE (idempotent)."""
        ...

    def close(self) -> None:
        """Release I/O; outputs at zero; -> CLOSED (idempotent)."""
        ...

    def diagnostics(self) -> dict:
        """Counters for the run summary (late reads, serial frame errors); may be empty."""
        ...


@runtime_checkable
class BatchSource(Protocol):
    """What a software plant offers the batched virtual-time loop (:mod:`hil.loop.batch`): its
    physics as arrays the compiled block steps in place, so that a block of ticks runs in one
    call with the same kernels, in the same order, as the tick-by-tick path (``wait`` then
    ``read`` then ``write``). A rig without one (hardware, a serial card) runs tick by tick.

    ``arrays``: the plant's arrays in the order the block kernel takes them; ``edge_params`` /
    ``edge_state``: the rig's edges (clock, DAC, drive gains, encoders; the tick, held torques,
    clip flag and count, last volts), ``edge_state`` loaded from the rig before a block and
    stored back by ``commit``. ``prepare(n)`` says how many of the next ``n`` ticks a block may
    run (fewer before a fault window: its ticks run tick by tick) and draws their noise into
    ``noise`` / ``sub_noise`` in the order the ticks would; ``commit(m)`` takes the block's
    ``m`` ticks into the rig (with the noise of any undone tick given back)."""

    arrays: tuple
    edge_params: np.ndarray
    edge_state: np.ndarray
    noise: np.ndarray
    sub_noise: np.ndarray

    def prepare(self, n: int) -> int: ...

    def commit(self, m: int) -> None: ...


class RigLifecycle:
    """State bookkeeping shared by rig implementations; they call the guards before acting."""

    def __init__(self) -> None:
        self.state = RigState.CONFIGURED

    def diagnostics(self) -> dict:
        return {}

    def _require(self, *allowed: RigState) -> None:
        if self.state not in allowed:
            names = ", ".join(s.value for s in allowed)
            raise RigStateError(f"rig is {self.state.value}; this call needs {names}")

    def _enter_armed(self) -> None:
        self._require(RigState.CONFIGURED)
        self.state = RigState.ARMED

    def _enter_active(self) -> None:
        self._require(RigState.ARMED)
        self.state = RigState.ACTIVE

    def _enter_safe(self) -> None:
        if self.state is not RigState.CLOSED:
            self.state = RigState.SAFE

    def _enter_closed(self) -> None:
        self.state = RigState.CLOSED


class VirtualClock:
    """Virtual time: every ``wait`` returns at once and calls ``advance`` (one period of physics).

    The first ``wait`` is tick 0 at t = 0 and advances nothing; tick k is at k * period. Never
    late: ``lateness_ns`` and ``skipped`` stay 0.
    """

    realtime = False

    def __init__(self, period: float, advance) -> None:
        self.period = period
        self._advance = advance
        self.pre_deadline: Callable[[], None] | None = None  # no deadlines: never run
        self.tick = -1
        self.lateness_ns = 0
        self.wake_ns = 0
        self.skipped = 0

    def start(self) -> None:
        self.tick = -1

    def wait(self) -> int:
        if self.tick >= 0:
            self._advance()
        self.tick += 1
        return self.tick


class WallClock:
    """Wall-clock pacing with absolute deadlines (no drift): deadline k = start + k * period.

    Sleeps until ``spin_s`` before the deadline (``time.sleep`` is clock_nanosleep on Linux),
    then busy-waits on ``perf_counter_ns``. After each wait ``lateness_ns`` is how late it woke
    and ``wake_ns`` when. A tick whose deadline passed by a whole period or more is skipped,
    not run late: the returned index jumps, ``skipped`` counts the ticks dropped, and
    ``advance`` (a software plant paced in real time) is called once per elapsed tick, so the
    physics keeps real time. Never fatal here; the scheduler's overrun policy decides.

    ``advance`` runs at the start of the wait, before the sleep: the plant integrates the
    coming period with the command just written (held, as the DAC holds it), so the sample at
    the deadline is ready when the loop wakes. The physics is the same as advancing after the
    wake, but the plant's ~10 µs run hot, right after the tick's own code, and not cold on the
    next tick's critical path (docs/wall-clock-tick.md: ~20 µs of the wall-clock compute).
    """

    realtime = True

    def __init__(self, period: float, advance=None, spin_s: float = 200e-6) -> None:
        self.period = period
        self._advance = advance
        self._period_ns = int(round(period * 1e9))
        self._spin_ns = int(spin_s * 1e9)
        self.pre_deadline: Callable[[], None] | None = None
        self.tick = -1
        self._deadline = 0
        self.late_ticks = 0
        self.lateness_ns = 0
        self.wake_ns = 0
        self.skipped = 0

    def start(self) -> None:
        self.tick = -1
        self._deadline = time.perf_counter_ns()
        self.late_ticks = 0
        self.skipped = 0

    def wait(self) -> int:
        if self.tick < 0:
            self._deadline = time.perf_counter_ns()
            self.tick = 0
            self.wake_ns = self._deadline
            self.lateness_ns = 0
            return 0
        self._deadline += self._period_ns
        step = 1
        advance = self._advance
        if advance is not None:
            advance()  # the coming tick's physics, now, while the loop's code and data are hot
        now = time.perf_counter_ns()
        behind = now - self._deadline
        if behind >= self._period_ns:  # whole periods missed: skip them, keep the grid
            missed = behind // self._period_ns
            self._deadline += missed * self._period_ns
            self.skipped += missed
            step += missed
            if advance is not None:
                for _ in range(missed):
                    advance()
                now = time.perf_counter_ns()
        remaining = self._deadline - now
        if remaining > self._spin_ns:
            time.sleep((remaining - self._spin_ns) * 1e-9)
            # after the idle gap, before the deadline: only with half the spin window left (a
            # sleep that overslept leaves no room, and the pass must not make the tick late)
            if self.pre_deadline is not None:
                if self._deadline - time.perf_counter_ns() > self._spin_ns // 2:
                    self.pre_deadline()
        while True:
            now = time.perf_counter_ns()
            if now >= self._deadline:
                break
        self.wake_ns = now
        self.lateness_ns = now - self._deadline
        if self.lateness_ns > self._period_ns // 2:
            self.late_ticks += 1
        self.tick += step
        return self.tick

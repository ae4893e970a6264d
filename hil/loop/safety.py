"""The loop's safety limits, checked every tick between compute and write (pure, no I/O).

:meth:`SafetyMonitor.check` looks at the tick's raw sample and record row and returns ``None``
or the one-line reason to stop; the scheduler then writes nothing, drives the outputs to zero
in the same tick and finishes the log with that reason. The limits are the rig file's
``[safety]`` table:

- no fresh gyro/encoder frame for ``max_stale_ticks`` ticks in a row (stale flags);
- more than ``max_frame_errors`` ticks with serial CRC errors within ``frame_error_window_ticks``;
- NaN or infinity anywhere in the raw sample or the loop's outputs;
- relative (gimbal-to-base) rate from the encoders above ``max_rate_dps``, or relative angle
  beyond ``max_angle_deg`` (over-speed, over-angle);
- a torque command at its limit for longer than ``max_torque_at_limit_s``;
- the remote ``abort`` command (authenticated, access-controlled, off by default), and the
  recorder process failing (a full disk), which the recorder reports in the same cell.

Accelerometer saturation is not here: it degrades the acceleration-feedback controllers to the
standard one (hil.loop.fused_loop), it does not stop the run.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hil.record import layout as R
from hil.config.rigfile import torque_limit
from hil.rig.interface import Status
from hil.units import DEG

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile

_STALE = int(Status.GYRO_STALE | Status.ENCODER_STALE)
_FRAME_ERROR = int(Status.FRAME_ERROR)
_ENC_STALE = int(Status.ENCODER_STALE)
_STOP_REASONS = {
    1.0: "abort requested over Zenoh (hil/<rig>/command/abort)",
    2.0: "the log's disk is full (or its file size limit reached): the recorder "
    "cannot write (nothing lost before it)",
    3.0: "the recorder process failed (see its error); the log is incomplete",
}
_ANGLE = (R.INDEX["az_angle_encoder"], R.INDEX["el_angle_encoder"])
_TORQUE = (R.INDEX["az_torque"], R.INDEX["el_torque"])
_LOOP0, _LOOP1 = R.LOOP0, R.LOOP_END


@njit(cache=True)
def _all_finite(row, lo, hi, accel, gyro) -> bool:
    for i in range(lo, hi):
        if not math.isfinite(row[i]):
            return False
    for x in accel:
        if not math.isfinite(x):
            return False
    for x in gyro:
        if not math.isfinite(x):
            return False
    return True


@njit(cache=True)
def check_kernel(lim, st, window, lay, status, row, accel, gyro, t, abort) -> int:
    """:meth:`SafetyMonitor.check` compiled, for the batched runs: 0, or the code of the first
    limit it trips (the monitor's Python check then says why in words, on the same tick). The
    state ``st`` (stale, errors, head, at_limit az el, previous angle az el, their times az el)
    and ``window`` change only when nothing trips. ``lim``: max_stale, max_errors, max_rate,
    max_angle az el, torque limit az el, max_at_limit; ``lay``: the record's angle and torque
    columns az el, the loop's first and end column, the stale, frame-error and encoder-stale
    bits."""
    if abort[0] != 0.0:
        return 1
    stale = st[0] + 1.0 if status & lay[6] else 0.0
    if stale >= lim[0]:
        return 2
    err = 1 if status & lay[7] else 0
    head = int(st[2])
    errors = st[1] + err - window[head]
    if errors > lim[1]:
        return 3
    for i in range(lay[4], lay[5]):
        if not math.isfinite(row[i]):
            return 4
    for x in accel:
        if not math.isfinite(x):
            return 4
    for x in gyro:
        if not math.isfinite(x):
            return 4
    fresh = not status & lay[8]
    at0, at1 = st[3], st[4]
    for i in range(2):
        a = row[lay[i]]
        if abs(a) > lim[3 + i]:
            return 5
        if fresh:
            prev, elapsed = st[5 + i], t - st[7 + i]
            if prev == prev and elapsed > 0 and abs(a - prev) > lim[2] * elapsed:
                return 6
        at = (at0 if i == 0 else at1) + 1.0 if abs(row[lay[2 + i]]) >= lim[5 + i] else 0.0
        if at > lim[7]:
            return 7
        if i == 0:
            at0 = at
        else:
            at1 = at
    st[0] = stale
    st[1] = errors
    window[head] = err
    st[2] = (head + 1) % window.shape[0]
    st[3] = at0
    st[4] = at1
    if fresh:
        st[5] = row[lay[0]]
        st[6] = row[lay[1]]
        st[7] = t
        st[8] = t
    return 0


class SafetyMonitor:
    def __init__(self, spec: RigFile, abort_flag: np.ndarray | None = None, limits=None) -> None:
        """``abort_flag``: a one-element array set non-zero by the remote abort command.
        ``limits``: a :class:`hil.config.rigfile.SafetySpec` other than the rig file's ``[safety]``
        (``spec.safety.for_identification()`` for the identification procedures)."""
        self.abort = abort_flag if abort_flag is not None else np.zeros(1)
        s = limits if limits is not None else spec.safety
        self.dt = spec.loop.period_s
        # the scheduler's limits, from the rig file alone (it has no defaults of its own)
        self.max_consecutive_overruns = spec.loop.max_consecutive_overruns
        self.max_stall_s = s.max_stall_ms * 1e-3
        self.max_stale = s.max_stale_ticks
        self.max_errors = s.max_frame_errors
        self.window = np.zeros(s.frame_error_window_ticks, dtype=np.int8)
        self.max_rate = s.max_rate_dps * DEG
        self.max_angle = (s.max_angle_deg[0] * DEG, s.max_angle_deg[1] * DEG)
        self.limit = (torque_limit(spec, "az") * (1 - 1e-9), torque_limit(spec, "el") * (1 - 1e-9))
        self.max_at_limit = int(math.ceil(s.max_torque_at_limit_s / self.dt))
        self.reset()

    def reset(self) -> None:
        self.stale = 0
        self.errors = 0
        self.head = 0
        self.window[:] = 0
        self.at_limit = [0, 0]
        self.prev_angle = [math.nan, math.nan]  # last fresh encoder angle per axis, and its time
        self.prev_t = [math.nan, math.nan]

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(limits, state, window, layout) for :func:`check_kernel`, the state as it is now
        (:meth:`load_state` takes it back after a batch)."""
        lim = np.array(
            [
                self.max_stale, self.max_errors, self.max_rate, *self.max_angle, *self.limit,
                self.max_at_limit,
            ],
            dtype=float,
        )  # fmt: skip
        st = np.array(
            [self.stale, self.errors, self.head, *self.at_limit, *self.prev_angle, *self.prev_t],
            dtype=float,
        )
        lay = np.array(
            [*_ANGLE, *_TORQUE, _LOOP0, _LOOP1, _STALE, _FRAME_ERROR, _ENC_STALE], dtype=np.int64
        )
        return lim, st, self.window, lay

    def load_state(self, st: np.ndarray) -> None:
        """The state :func:`check_kernel` left (the window is shared, in place)."""
        v = st.tolist()
        self.stale, self.errors, self.head = int(v[0]), int(v[1]), int(v[2])
        self.at_limit = [int(v[3]), int(v[4])]
        self.prev_angle = [v[5], v[6]]
        self.prev_t = [v[7], v[8]]

    def check(self, sample, row: np.ndarray) -> str | None:
        """None, or why the loop must stop now."""
        if self.abort[0]:
            return _STOP_REASONS.get(self.abort[0], "the recorder process failed")
        status = sample.status
        if status & _STALE:
            self.stale += 1
            if self.stale >= self.max_stale:
                return (
                    f"no fresh gyro/encoder frame for {self.stale} ticks "
                    f"(safety.max_stale_ticks = {self.max_stale})"
                )
        else:
            self.stale = 0
        err = 1 if status & _FRAME_ERROR else 0
        w = self.window
        self.errors += err - int(w[self.head])
        w[self.head] = err
        self.head = (self.head + 1) % w.shape[0]
        if self.errors > self.max_errors:
            return (
                f"serial CRC errors on {self.errors} of the last {w.shape[0]} ticks "
                f"(safety.max_frame_errors = {self.max_errors})"
            )
        if not _all_finite(row, _LOOP0, _LOOP1, sample.accel_v, sample.gyro_dps):
            return "NaN or infinity in the loop (sensor value or computed state)"
        fresh = not status & _ENC_STALE  # held encoder values say nothing about speed
        for i, axis in enumerate(("az", "el")):
            a = row[_ANGLE[i]]
            if abs(a) > self.max_angle[i]:
                return (
                    f"{axis} over-angle: {a / DEG:.2f} deg relative to the base "
                    f"(safety.max_angle_deg = {self.max_angle[i] / DEG:g})"
                )
            if fresh:
                # since the last fresh sample: more than one period after skipped or stale ticks
                prev, elapsed = self.prev_angle[i], sample.t - self.prev_t[i]
                self.prev_angle[i], self.prev_t[i] = a, sample.t
                if prev == prev and elapsed > 0 and abs(a - prev) > self.max_rate * elapsed:
                    return (
                        f"{axis} over-speed: {abs(a - prev) / elapsed / DEG:.1f} deg/s "
                        f"relative to the base (safety.max_rate_dps = {self.max_rate / DEG:g})"
                    )
            if abs(row[_TORQUE[i]]) >= self.limit[i]:
                self.at_limit[i] += 1
                if self.at_limit[i] > self.max_at_limit:
                    return (
                        f"{axis} torque at its limit for {self.at_limit[i] * self.dt:.3f} s "
                        f"(safety.max_torque_at_limit_s = {self.max_at_limit * self.dt:g})"
                    )
            else:
                self.at_limit[i] = 0
        return None

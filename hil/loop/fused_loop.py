"""One tick of the fused control loop, as pure computation (no I/O, no clock).

raw sample -> :class:`InertialSensing` (SI, calibration and zero offsets, saturation check,
array angular acceleration, rotation into the azimuth axis) -> one :class:`FusedRateFilter` per
axis (3.2.3; a rate-only update when the array is invalid for that axis; with
``estimator.rate_hz`` a multiple of the loop rate, one filter step per inertial sample of the
tick, as the thesis's real-time model ran its filter at 5 kHz inside the 1 kHz loop, 4.1.9) -> the chosen
controller per axis (:mod:`hil.control.laws`: standard PII2, load torque estimator, inner
acceleration loop, state-derivative LQR) -> torque volts. A switch of an acceleration-feedback
controller to its standard fallback (and back) is recorded per tick and as an event.

The stabilization error (the thesis's metric, 3.5: "obtained by integrating the angular
velocity signal") is the running integral of the loop's measured inertial rate, the fused
gyro/array estimate the controller acts on. The integral of the raw gyro rate is kept beside it
as a diagnostic: it differs at low frequency because the filter gives the array's acceleration a
non-zero weight at DC, so white array noise random-walks the raw-gyro integral (about 50-85 urad
over 20 s at the thesis's covariances per 1 kHz sample) while the loop holds the fused one;
integrating the fused rate is what reproduces the thesis's 31 / 13 urad (Table 3.2).

Everything is preallocated in ``__init__``; ``step`` writes the record row by index.
"""

from __future__ import annotations

import numpy as np

from hil.record import layout as R
from hil.config.rigfile import samples_per_tick
from hil.control.design import make_controller
from hil.control.kernels import CompiledController
from hil.control.kind import controller_kind
from hil.estimation.kalman import FusedRateFilter
from hil.rig.interface import RawSample
from hil.estimation.sensing import InertialSensing
from hil.units import torque_to_volts

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


# what a controller mode switch is logged as (hil.control.laws: the mode after the switch)
_SWITCH = (
    "back to {}: array acceleration valid, bearing driven",
    "fallback to standard: array acceleration invalid",
    "fallback to standard: bearing not driven by the base (no friction compensation)",
)


class FusedLoop:
    def __init__(self, spec: RigFile, controller: str = "standard") -> None:
        dt = spec.loop.period_s
        self.dt = dt
        self.sensing = InertialSensing(spec)
        est = spec.estimator
        self.per_tick = samples_per_tick(spec)  # filter steps per tick (estimator.rate_hz)
        self._multirate = self.per_tick > 1
        self.kf_az = FusedRateFilter.from_spec(dt / self.per_tick, est)
        self.kf_el = FusedRateFilter.from_spec(dt / self.per_tick, est)
        ax = spec.axes
        self._gain_az = ax.az.drive_gain_nm_per_v
        self._gain_el = ax.el.drive_gain_nm_per_v
        self.controller = controller
        self.ctl_az = make_controller(controller, "az", spec, dt)
        self.ctl_el = make_controller(controller, "el", spec, dt)
        self.compiled = False
        """Both axes' controllers are their compiled forms (:meth:`use_compiled`)."""
        self.events: list[tuple[float, str, str]] = []  # (time, axis, what): rare, not per tick
        self.err_az = 0.0
        self.err_el = 0.0
        self.gyro_int_az = 0.0
        self.gyro_int_el = 0.0
        self.volts_az = 0.0
        self.volts_el = 0.0
        self.rate_ref_az = 0.0  # inertial rate references (rad/s): 0 for stabilization
        self.rate_ref_el = 0.0

    def use_compiled(self) -> bool:
        """Swap both axes' controllers for their compiled forms (:mod:`hil.control.kernels`,
        as the kind declares them), so that the batched virtual-time path can step them; False
        (nothing swapped) when the kind declares none."""
        if self.compiled:
            return True
        kind = controller_kind(self.controller)
        compiled = getattr(kind, "compiled", None)
        law_az = compiled(self.ctl_az) if compiled else None
        law_el = compiled(self.ctl_el) if compiled else None
        if law_az is None or law_el is None:
            return False
        self.ctl_az = CompiledController(law_az, self.ctl_az)
        self.ctl_el = CompiledController(law_el, self.ctl_el)
        self.compiled = True
        return True

    def step(self, s: RawSample, row: np.ndarray) -> None:
        """Process one raw sample; set ``volts_az``/``volts_el`` and fill the record ``row``."""
        dt = self.dt
        m = self.sensing
        kf_az, kf_el = self.kf_az, self.kf_el
        if self._multirate:  # the tick's earlier samples at estimator.rate_hz
            meas = m.update_earlier(s)
            kf_az.step_rows(meas, 0, 1, 4)
            kf_el.step_rows(meas, 2, 3, 5)
        m.update(s, row)  # writes the raw signals and the sensing results into the row
        rate_az, rate_el = m.rate_az, m.rate_el
        kf_az.step(rate_az, m.accel_az, m.accel_valid_az)
        kf_el.step(rate_el, m.accel_el, m.accel_valid_el)
        # stabilization error: integral of the measured (fused) inertial rate (3.5)
        w_az, w_el = kf_az.rate, kf_el.rate
        self.err_az += w_az * dt
        self.err_el += w_el * dt
        self.gyro_int_az += rate_az * dt
        self.gyro_int_el += rate_el * dt
        ctl_az, ctl_el = self.ctl_az, self.ctl_el
        mode_az, mode_el = ctl_az.mode, ctl_el.mode
        t_az = ctl_az.step(
            w_az, kf_az.accel, m.accel_valid_az, self.rate_ref_az, rel_angle=m.angle_az
        )
        t_el = ctl_el.step(
            w_el, kf_el.accel, m.accel_valid_el, self.rate_ref_el, rel_angle=m.angle_el
        )
        if ctl_az.mode != mode_az or ctl_el.mode != mode_el:
            self._log_switch(s.t, mode_az, mode_el)
        v_az = torque_to_volts(t_az, self._gain_az)
        v_el = torque_to_volts(t_el, self._gain_el)
        self.volts_az = v_az
        self.volts_el = v_el
        row[R.T] = s.t
        row[R.STATUS] = s.status
        i = R.FUSED0
        row[i] = w_az
        row[i + 1] = kf_az.accel
        row[i + 2] = w_el
        row[i + 3] = kf_el.accel
        row[i + 4] = t_az
        row[i + 5] = t_el
        row[i + 6] = v_az
        row[i + 7] = v_el
        row[i + 8] = self.err_az
        row[i + 9] = self.err_el
        row[i + 10] = self.gyro_int_az
        row[i + 11] = self.gyro_int_el
        row[i + 12] = ctl_az.mode
        row[i + 13] = ctl_el.mode

    def switch_text(self, mode: int) -> str:
        """What a switch to controller ``mode`` is logged as."""
        return _SWITCH[mode].format(self.controller)

    def _log_switch(self, t: float, mode_az: int, mode_el: int) -> None:
        for axis, ctl, before in (("az", self.ctl_az, mode_az), ("el", self.ctl_el, mode_el)):
            if ctl.mode != before:
                self.events.append((t, axis, self.switch_text(ctl.mode)))

"""One tick of the fused control loop, as pure computation (no I/O, no clock).

raw sample -> SI (:mod:`hil.units` factors, calibration from the rig file) -> angular
acceleration from the array (eqs. 2.44-2.46 / r) -> rotation into the azimuth axis through the
elevation encoder angle (4.1.4) -> one :class:`RateKalmanFilter` per axis (3.2.3) -> the
standard PII2 controller per axis (eq. 2.106) -> torque volts.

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

import math

import numpy as np

from hil import records as R
from hil.controllers import PII2RateController
from hil.estimation import RateKalmanFilter
from hil.kinematics import AccelerometerArray
from hil.rig import RawSample
from hil.units import DEG, rad_per_count


class FusedLoop:
    def __init__(self, spec) -> None:
        dt = 1.0 / spec.loop.rate_hz
        self.dt = dt
        acc = spec.accelerometers
        self.array = AccelerometerArray.from_spec(acc)
        self._bias = np.array([c.bias_v for c in acc.channels])
        self._inv_scale = np.array([1.0 / c.scale_v_per_mps2 for c in acc.channels])
        self._accel = np.zeros(12)
        self._alpha = np.zeros(3)
        self._gyro_index = [spec.gyros.axes.index(a) for a in ("x", "y", "z")]
        self._rad_per_count_az = rad_per_count(spec.axes.az.encoder_counts_per_rev)
        self._rad_per_count_el = rad_per_count(spec.axes.el.encoder_counts_per_rev)
        est = spec.estimator
        self.kf_az = RateKalmanFilter.from_spec(dt, est)
        self.kf_el = RateKalmanFilter.from_spec(dt, est)
        ax = spec.axes
        self._gain_az = ax.az.drive_gain_nm_per_v
        self._gain_el = ax.el.drive_gain_nm_per_v
        self._limit_v_az = ax.az.output_limit_v
        self._limit_v_el = ax.el.output_limit_v
        std = spec.controllers.standard
        self.ctl_az = PII2RateController.from_gains(std.az, dt, ax.az.output_limit_v * self._gain_az)
        self.ctl_el = PII2RateController.from_gains(std.el, dt, ax.el.output_limit_v * self._gain_el)
        self.err_az = 0.0
        self.err_el = 0.0
        self.gyro_int_az = 0.0
        self.gyro_int_el = 0.0
        self.volts_az = 0.0
        self.volts_el = 0.0

    def step(self, s: RawSample, row: list[float]) -> None:
        """Process one raw sample; set ``volts_az``/``volts_el`` and fill ``row``."""
        dt = self.dt
        # raw -> SI
        accel = self._accel
        np.subtract(s.accel_v, self._bias, out=accel)
        np.multiply(accel, self._inv_scale, out=accel)
        alpha = self.array.solve(accel, self._alpha)
        ax_, ay_, az_ = alpha.tolist()
        g = s.gyro_dps.tolist()
        gi = self._gyro_index
        wx, wy, wz = g[gi[0]] * DEG, g[gi[1]] * DEG, g[gi[2]] * DEG
        c_az, c_el = s.encoder_counts.tolist()
        q_az = c_az * self._rad_per_count_az
        q_el = c_el * self._rad_per_count_el
        # elevation body -> azimuth axis (rotation through the elevation angle, 4.1.4)
        se, ce = math.sin(q_el), math.cos(q_el)
        rate_az = ce * wz - se * wx
        acc_az = ce * az_ - se * ax_
        rate_el = wy
        acc_el = ay_
        # fusion
        kf_az, kf_el = self.kf_az, self.kf_el
        kf_az.step(rate_az, acc_az)
        kf_el.step(rate_el, acc_el)
        # stabilization error: integral of the measured (fused) inertial rate (3.5)
        self.err_az += kf_az.rate * dt
        self.err_el += kf_el.rate * dt
        self.gyro_int_az += rate_az * dt
        self.gyro_int_el += rate_el * dt
        # control
        t_az = self.ctl_az.step(kf_az.rate)
        t_el = self.ctl_el.step(kf_el.rate)
        v_az = t_az / self._gain_az
        v_el = t_el / self._gain_el
        self.volts_az = v_az
        self.volts_el = v_el
        # record
        row[R.T] = s.t
        row[R.ACCEL_V:R.ACCEL_V + 12] = s.accel_v.tolist()
        row[R.GYRO_DPS:R.GYRO_DPS + 3] = g
        row[R.ENCODER] = c_az
        row[R.ENCODER + 1] = c_el
        row[R.STATUS] = s.status
        row[R.LOOP0:R.LOOP0 + 21] = (
            ax_, ay_, az_, rate_az, acc_az, rate_el, acc_el, q_az, q_el,
            kf_az.rate, kf_az.accel, kf_el.rate, kf_el.accel,
            t_az, t_el, v_az, v_el, self.err_az, self.err_el, self.gyro_int_az, self.gyro_int_el,
        )

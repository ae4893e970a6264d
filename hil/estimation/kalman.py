"""Per-axis fusion of gyro rate and array angular acceleration (thesis 3.2.3, 3.2.4).

Constant-jerk kinematic model, state x = [angle, rate, acceleration, jerk] (eq. 3.1),
measurements y = [rate, acceleration] (eq. 3.2), or the rate alone for the rate-only filter of
3.2.4. Q is zero except the jerk entry (the "modeling noise covariance", 1e9 in the thesis),
added once per filter step; R = diag(rate, acceleration) measurement covariances (0.0054,
58.25). The thesis states them in degree units; these filters run in SI, so every covariance
is scaled by (pi/180)^2, which leaves gains and frequency responses unchanged (linear model).
The step is the loop's sample time. Which step reproduces the thesis's variance figures
(0.2 ms, its 5 kHz rate) is worked out in :mod:`hil.estimation.filter_analysis`.

:class:`RateKalmanFilter` is the reference (filterpy's ``KalmanFilter``, the full 4-state
model). :class:`FusedRateFilter` is the hot-path form: the same time-varying filter in plain
floats on the [rate, acceleration, jerk] part only (the angle is unobservable and feeds nothing
else, so gains and estimates are identical; tests pin it to the reference to 1e-9), about ten
times cheaper and allocation-free. When the array's acceleration is invalid for a tick
(saturated channel, 5.2) both forms do a rate-only measurement update for that tick.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hil.units import deg2_to_rad2

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hil.config.rigfile import EstimatorSpec

P0 = (1.0, 1.0, 1e2, 1e4)
"""Initial covariance diagonal [angle, rate, acceleration, jerk] in SI (large: no prior)."""


def constant_jerk_model(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """State transition F of eq. 3.1 and measurement matrix H of eq. 3.2."""
    F = np.array(
        [
            [1.0, dt, dt * dt / 2.0, dt * dt * dt / 6.0],
            [0.0, 1.0, dt, dt * dt / 2.0],
            [0.0, 0.0, 1.0, dt],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    H = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return F, H


class RateKalmanFilter:
    """Reference filter for one axis (filterpy ``KalmanFilter``, SI units)."""

    def __init__(
        self,
        dt: float,
        q_jerk_deg: float,
        r_rate_dps2: float,
        r_accel_dps2: float,
        rate_only: bool = False,
    ):
        from filterpy.kalman import KalmanFilter  # the reference only (it imports matplotlib)

        F, H = constant_jerk_model(dt)
        self.rate_only = rate_only
        kf = KalmanFilter(dim_x=4, dim_z=1 if rate_only else 2)
        kf.F = F
        kf.Q = np.zeros((4, 4))
        kf.Q[3, 3] = deg2_to_rad2(q_jerk_deg)
        self._R2 = np.diag([deg2_to_rad2(r_rate_dps2), deg2_to_rad2(r_accel_dps2)])
        self._R1 = self._R2[:1, :1].copy()
        self._H2 = H
        self._H1 = H[:1].copy()
        kf.H = self._H1 if rate_only else self._H2
        kf.R = self._R1 if rate_only else self._R2
        kf.P = np.diag(P0)
        self.kf = kf
        self.rate = 0.0
        self.accel = 0.0

    def step(self, rate_meas: float, accel_meas: float, accel_valid: bool = True) -> None:
        """One predict/update (eqs. 2.101-2.105); estimates in ``rate`` and ``accel``."""
        kf = self.kf
        kf.predict()
        if self.rate_only:
            kf.update(np.array([rate_meas]))
        elif accel_valid:
            kf.update(np.array([rate_meas, accel_meas]))
        else:
            kf.update(np.array([rate_meas]), R=self._R1, H=self._H1)
        self.rate = float(kf.x[1, 0])
        self.accel = float(kf.x[2, 0])


@njit(cache=True, error_model="numpy")
def _fused_step(x, rate_meas, accel_meas, accel_valid):
    """One predict/update of :class:`FusedRateFilter`; x = [dt, dt^2/2, q, r_rate, r_accel,
    rate_only, w, a, j, p00, p01, p02, p11, p12, p22]."""
    dt, h, q = x[0], x[1], x[2]
    # predict: x = F x with F = [[1, dt, h], [0, 1, dt], [0, 0, 1]]
    w = x[6] + dt * x[7] + h * x[8]
    a = x[7] + dt * x[8]
    j = x[8]
    p00, p01, p02, p11, p12, p22 = x[9], x[10], x[11], x[12], x[13], x[14]
    # P = F P F' + Q (eq. 2.102)
    f00 = p00 + dt * p01 + h * p02
    f01 = p01 + dt * p11 + h * p12
    f02 = p02 + dt * p12 + h * p22
    f11 = p11 + dt * p12
    f12 = p12 + dt * p22
    p00 = f00 + dt * f01 + h * f02
    p01 = f01 + dt * f02
    p02 = f02
    p11 = f11 + dt * f12
    p12 = f12
    p22 = p22 + q
    if x[5] > 0.5 or not accel_valid:
        # rate measurement only (eqs. 2.103-2.105 with H = [1, 0, 0])
        s = p00 + x[3]
        k0, k1, k2 = p00 / s, p01 / s, p02 / s
        e = rate_meas - w
        w += k0 * e
        a += k1 * e
        j += k2 * e
        x[9] = p00 - k0 * p00
        x[10] = p01 - k0 * p01
        x[11] = p02 - k0 * p02
        x[12] = p11 - k1 * p01
        x[13] = p12 - k1 * p02
        x[14] = p22 - k2 * p02
    else:
        s00 = p00 + x[3]
        s11 = p11 + x[4]
        det = s00 * s11 - p01 * p01
        i00, i01, i11 = s11 / det, -p01 / det, s00 / det
        # K = P[:, :2] S^-1 (eq. 2.103)
        k00 = p00 * i00 + p01 * i01
        k01 = p00 * i01 + p01 * i11
        k10 = p01 * i00 + p11 * i01
        k11 = p01 * i01 + p11 * i11
        k20 = p02 * i00 + p12 * i01
        k21 = p02 * i01 + p12 * i11
        e0 = rate_meas - w
        e1 = accel_meas - a
        w += k00 * e0 + k01 * e1  # eq. 2.104
        a += k10 * e0 + k11 * e1
        j += k20 * e0 + k21 * e1
        # P = P - K (H P), H P = rows 0 and 1 of P (eq. 2.105)
        x[9] = p00 - k00 * p00 - k01 * p01
        x[10] = p01 - k00 * p01 - k01 * p11
        x[11] = p02 - k00 * p02 - k01 * p12
        x[12] = p11 - k10 * p01 - k11 * p11
        x[13] = p12 - k10 * p02 - k11 * p12
        x[14] = p22 - k20 * p02 - k21 * p12
    x[6] = w
    x[7] = a
    x[8] = j
    return w, a


@njit(cache=True, error_model="numpy")
def _fused_steps(x, meas, rate_col, accel_col, valid_col):
    """:func:`_fused_step` on each row of ``meas`` (the given columns: rate, acceleration,
    validity > 0.5), in order."""
    for k in range(meas.shape[0]):
        _fused_step(x, meas[k, rate_col], meas[k, accel_col], meas[k, valid_col] > 0.5)


class FusedRateFilter:
    """Hot-path form of the same filter: [rate, acceleration, jerk], time-varying.

    Covariance kept as its six distinct entries; predict P = F P F' + Q (eq. 2.102), update
    K = P H' (H P H' + R)^-1, x += K (y - H x), P = (I - K H) P (eqs. 2.103-2.105); compiled
    with numba (state in one float64 array, no allocation per step).
    """

    __slots__ = ("x", "rate", "accel")

    def __init__(
        self,
        dt: float,
        q_jerk_deg: float,
        r_rate_dps2: float,
        r_accel_dps2: float,
        rate_only: bool = False,
    ):
        self.x = np.array(
            [
                dt,
                dt * dt / 2.0,
                deg2_to_rad2(q_jerk_deg),
                deg2_to_rad2(r_rate_dps2),
                deg2_to_rad2(r_accel_dps2),
                1.0 if rate_only else 0.0,
                0.0,
                0.0,
                0.0,
                P0[1],
                0.0,
                0.0,
                P0[2],
                0.0,
                P0[3],
            ]
        )
        self.rate = 0.0
        self.accel = 0.0

    @classmethod
    def from_spec(cls, dt: float, spec: EstimatorSpec) -> FusedRateFilter:
        """The filter of a rig file's ``[estimator]`` table (one per axis) at loop step ``dt``."""
        return cls(
            dt,
            spec.q_jerk_deg,
            spec.r_rate_dps2,
            spec.r_accel_dps2,
            rate_only=spec.rate_only,
        )

    def step(self, rate_meas: float, accel_meas: float, accel_valid: bool = True) -> None:
        self.rate, self.accel = _fused_step(self.x, rate_meas, accel_meas, accel_valid)

    def step_rows(self, meas: np.ndarray, rate_col: int, accel_col: int, valid_col: int) -> None:
        """One step per row of ``meas`` (a tick's earlier samples); ``rate`` / ``accel`` are
        left as they were (the tick's own step follows)."""
        _fused_steps(self.x, meas, rate_col, accel_col, valid_col)

"""Per-axis fusion of gyro rate and array angular acceleration (thesis 3.2.3), with filterpy.

Constant-jerk kinematic model, state x = [angle, rate, acceleration, jerk] (eq. 3.1),
measurements y = [rate, acceleration] (eq. 3.2). Q is zero except the jerk entry (the
"modeling noise covariance", 1e9 in the thesis), R = diag(rate, acceleration) measurement
covariances (0.0054, 58.25). The thesis states them in degree units; this filter runs in SI,
so every covariance is scaled by (pi/180)^2, which leaves the filter's gains and its
frequency responses unchanged (the model is linear). Q is added once per step of the loop's
sample time ``dt`` (1 ms at 1 kHz); issue 3 works out which step reproduces the thesis's
variance figures.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

from hil.units import deg2_to_rad2


def constant_jerk_model(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """State transition F of eq. 3.1 and measurement matrix H of eq. 3.2."""
    F = np.array(
        [
            [1.0, dt, dt * dt / 2.0, dt**3 / 6.0],
            [0.0, 1.0, dt, dt * dt / 2.0],
            [0.0, 0.0, 1.0, dt],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    H = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return F, H


class RateKalmanFilter:
    """Fused rate/acceleration estimate for one axis (filterpy ``KalmanFilter``, SI units)."""

    def __init__(self, dt: float, q_jerk_deg: float, r_rate_dps2: float, r_accel_dps2: float):
        F, H = constant_jerk_model(dt)
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.F = F
        kf.H = H
        kf.Q = np.zeros((4, 4))
        kf.Q[3, 3] = deg2_to_rad2(q_jerk_deg)
        kf.R = np.diag([deg2_to_rad2(r_rate_dps2), deg2_to_rad2(r_accel_dps2)])
        kf.P = np.diag([1.0, 1.0, 1e2, 1e4])
        self.kf = kf
        self._z = np.zeros(2)
        self.rate = 0.0
        self.accel = 0.0

    @classmethod
    def from_spec(cls, dt: float, spec) -> RateKalmanFilter:
        return cls(dt, spec.q_jerk_deg, spec.r_rate_dps2, spec.r_accel_dps2)

    def step(self, rate_meas: float, accel_meas: float) -> None:
        """One predict/update (eqs. 2.101-2.105); estimates in ``rate`` and ``accel``."""
        z = self._z
        z[0] = rate_meas
        z[1] = accel_meas
        kf = self.kf
        kf.predict()
        kf.update(z)
        x = kf.x
        self.rate = x[1, 0]
        self.accel = x[2, 0]

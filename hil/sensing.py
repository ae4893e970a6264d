"""Raw rig signals to the per-axis measurements the filters use (pure, no I/O).

:class:`InertialSensing` converts one :class:`hil.rig.RawSample` to SI with the rig file's
calibration (per-channel scale and bias) and the run's zero offsets, checks every accelerometer
channel against its range, solves the array for the angular acceleration (eq. 2.13 / 2.44-2.46)
and rotates the elevation-body signals into the azimuth axis through the elevation encoder
angle (4.1.4): w_az = cos(eps) wz - sin(eps) wx, the same for the acceleration.

Saturation (5.2): a channel at or beyond ``saturation_fraction`` of its range makes every
angular-acceleration axis that uses it invalid (a saturated sum is wrong, not merely clipped);
the result goes into the sample's status flags and into ``accel_valid_az`` / ``accel_valid_el``.

:class:`OffsetZeroing` averages the raw signals at rest at the start of a run (3.2.2, 4.2) and
refuses when the rig is visibly moving.
"""

from __future__ import annotations

import math

import numpy as np

from hil.kinematics import AccelerometerArray
from hil.rig import RawSample, Status
from hil.units import DEG, counts_to_rad, g_to_mps2, rad_per_count

ALPHA_INVALID = (Status.ALPHA_X_INVALID, Status.ALPHA_Y_INVALID, Status.ALPHA_Z_INVALID)


class InertialSensing:
    def __init__(self, spec) -> None:
        acc = spec.accelerometers
        self.array = AccelerometerArray.from_spec(acc)
        n = len(acc.channels)
        self._scale = np.array([c.scale_v_per_mps2 for c in acc.channels])
        self._bias_v = np.array([c.bias_v for c in acc.channels])
        self._offset_v = np.zeros(n)  # zeroing result, volts
        self._zero_v = self._bias_v.copy()  # bias + offset
        self._inv_scale = 1.0 / self._scale
        self._limit = g_to_mps2(acc.range_g) * acc.saturation_fraction  # m/s^2
        self._accel = np.zeros(n)
        self._abs = np.zeros(n)
        self._alpha = np.zeros(3)
        # channels that feed each angular-acceleration axis, as a boolean mask per axis
        self._masks = [np.isin(np.arange(n), self.array.affects[i]) for i in range(3)]
        self._gyro_index = [spec.gyros.axes.index(a) for a in ("x", "y", "z")]
        self._gyro_offset = [0.0, 0.0, 0.0]  # deg/s, zeroing result
        self._rpc_az = rad_per_count(spec.axes.az.encoder_counts_per_rev)
        self._rpc_el = rad_per_count(spec.axes.el.encoder_counts_per_rev)
        self.alpha = (0.0, 0.0, 0.0)
        self.rate_az = self.accel_az = self.rate_el = self.accel_el = 0.0
        self.angle_az = self.angle_el = 0.0
        self.accel_valid_az = self.accel_valid_el = True

    def set_offsets(self, accel_offset_v: np.ndarray, gyro_offset_dps) -> None:
        """Zero offsets (volts per accelerometer channel, deg/s per gyro) from :class:`OffsetZeroing`."""
        self._offset_v = np.asarray(accel_offset_v, dtype=float).copy()
        self._zero_v = self._bias_v + self._offset_v
        self._gyro_offset = [float(v) for v in gyro_offset_dps]

    @property
    def accel_offset_v(self) -> np.ndarray:
        return self._offset_v

    @property
    def gyro_offset_dps(self) -> list[float]:
        return list(self._gyro_offset)

    def update(self, s: RawSample) -> None:
        """Convert one raw sample; results in the attributes; validity flags into ``s.status``."""
        accel = self._accel
        # range check on the calibrated but not zeroed value: the sensor's range is absolute
        np.subtract(s.accel_v, self._bias_v, out=accel)
        np.multiply(accel, self._inv_scale, out=accel)
        np.abs(accel, out=self._abs)
        status = s.status
        if self._abs.max() >= self._limit:
            sat = self._abs >= self._limit
            status |= Status.ACCEL_SATURATED
            for i in range(3):
                if (sat & self._masks[i]).any():
                    status |= ALPHA_INVALID[i]
            s.status = int(status)
        np.subtract(s.accel_v, self._zero_v, out=accel)
        np.multiply(accel, self._inv_scale, out=accel)
        ax, ay, az = self.array.solve(accel, self._alpha).tolist()
        self.alpha = (ax, ay, az)
        g = s.gyro_dps.tolist()
        gi, go = self._gyro_index, self._gyro_offset
        wx = (g[gi[0]] - go[0]) * DEG
        wy = (g[gi[1]] - go[1]) * DEG
        wz = (g[gi[2]] - go[2]) * DEG
        c_az, c_el = s.encoder_counts.tolist()
        eps = c_el * self._rpc_el
        self.angle_az = c_az * self._rpc_az
        self.angle_el = eps
        se, ce = math.sin(eps), math.cos(eps)
        self.rate_az = ce * wz - se * wx
        self.accel_az = ce * az - se * ax
        self.rate_el = wy
        self.accel_el = ay
        x_bad = status & Status.ALPHA_X_INVALID
        z_bad = status & Status.ALPHA_Z_INVALID
        # the azimuth acceleration uses x only when the elevation is away from zero
        self.accel_valid_az = not (z_bad or (x_bad and abs(se) > 1e-9))
        self.accel_valid_el = not (status & Status.ALPHA_Y_INVALID)


class ZeroingRefused(RuntimeError):
    """The rig moved while the offsets were being averaged."""


class OffsetZeroing:
    """Average raw accelerometer volts and gyro rates at rest (3.2.2, 4.2: drift compensation).

    ``add(sample)`` per tick while the rig is armed with zero output; ``result()`` returns
    (accelerometer offsets in volts relative to the channel bias, gyro offsets in deg/s), or
    raises :class:`ZeroingRefused` when a gyro's RMS variation or an encoder's span shows motion.
    """

    def __init__(self, spec, n_samples: int) -> None:
        self.n_samples = n_samples
        self.max_rate_dps = spec.zeroing.max_rate_dps
        self.max_encoder_rad = spec.zeroing.max_encoder_deg * DEG
        self.accelerometers = spec.zeroing.accelerometers
        self.gyros = spec.zeroing.gyros
        self._bias_v = np.array([c.bias_v for c in spec.accelerometers.channels])
        self._cpr = (spec.axes.az.encoder_counts_per_rev, spec.axes.el.encoder_counts_per_rev)
        self._accel = np.zeros((n_samples, len(spec.accelerometers.channels)))
        self._gyro = np.zeros((n_samples, 3))
        self._enc = np.zeros((n_samples, 2))
        self.count = 0

    @property
    def done(self) -> bool:
        return self.count >= self.n_samples

    def add(self, s: RawSample) -> None:
        i = self.count
        self._accel[i] = s.accel_v
        self._gyro[i] = s.gyro_dps
        self._enc[i] = s.encoder_counts
        self.count += 1

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        n = self.count
        if n == 0:
            return np.zeros(self._accel.shape[1]), np.zeros(3)
        gyro = self._gyro[:n]
        # motion shows as variation about the mean (a constant gyro offset is what is removed)
        spread = gyro.std(axis=0)
        for axis, value in zip("xyz", spread):
            if value > self.max_rate_dps:
                raise ZeroingRefused(
                    f"zeroing refused: the rig is moving (gyro {axis} varies by {value:.3g} deg/s "
                    f"RMS over {n} samples; allowed at rest: <= {self.max_rate_dps:g} deg/s, "
                    "field zeroing.max_rate_dps). Stop the motion platform and run again.")
        for k, name in enumerate(("azimuth", "elevation")):
            span = counts_to_rad(np.ptp(self._enc[:n, k]), self._cpr[k])
            if span > self.max_encoder_rad:
                raise ZeroingRefused(
                    f"zeroing refused: the {name} axis moved {span / DEG:.3g} deg during zeroing "
                    f"(allowed: <= {self.max_encoder_rad / DEG:g} deg, field zeroing.max_encoder_deg)")
        accel = self._accel[:n].mean(axis=0) - self._bias_v
        return (accel if self.accelerometers else np.zeros_like(accel),
                gyro.mean(axis=0) if self.gyros else np.zeros(3))

"""Raw rig signals to the per-axis measurements the filters use (pure, no I/O).

:class:`InertialSensing` converts one :class:`hil.rig.interface.RawSample` to SI with the rig file's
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

from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from hil import portable_math as pm
from hil.kernel_cache import drop_if_stale
from hil.record import layout as R
from hil.estimation.kinematics import AccelerometerArray
from hil.rig.interface import RawSample, Status
from hil.units import DEG, counts_to_rad, g_to_mps2, rad_per_count

pm.register()  # sin and cos with the same bits on every machine, compiled in

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


def kernel_layout() -> np.ndarray:
    """The record columns and status bits :func:`_sense` uses, passed as an argument: numba's
    cache keys a compiled kernel on its own source file only, so constants it read from
    :mod:`hil.record.layout` or :mod:`hil.rig.interface` as globals would stay baked in after those change."""
    return np.array(
        [
            R.ACCEL_V,
            R.GYRO_DPS,
            R.ENCODER,
            R.LOOP0,
            int(Status.ACCEL_SATURATED),
            int(Status.ALPHA_X_INVALID),
            int(Status.ALPHA_Y_INVALID),
            int(Status.ALPHA_Z_INVALID),
        ],
        dtype=np.int64,
    )


@njit(cache=True, inline="always")
def _saturation_status(accel_v, bias_v, inv_scale, limit, masks, status, layout):
    """``status`` with the saturation bit and each angular-acceleration axis's invalid bit set
    for the channels at their range (checked before zeroing: the range is absolute, 5.2)."""
    ACCEL_SATURATED, ALPHA_X, ALPHA_Y, ALPHA_Z = layout[4], layout[5], layout[6], layout[7]
    bad = 0
    for ch in range(accel_v.shape[0]):
        f = (accel_v[ch] - bias_v[ch]) * inv_scale[ch]
        if f >= limit or f <= -limit:
            bad |= 1
            for i in range(3):
                if masks[i, ch]:
                    bad |= 2 << i
    if bad:
        status |= ACCEL_SATURATED
        if bad & 2:
            status |= ALPHA_X
        if bad & 4:
            status |= ALPHA_Y
        if bad & 8:
            status |= ALPHA_Z
    return status


@njit(cache=True, inline="always")
def _record_sensing(row, accel_v, gyro_dps, enc, out, layout):
    """The raw signals and the sensing results (``out``) into the record row."""
    R_ACCEL, R_GYRO, R_ENC, R_LOOP = layout[0], layout[1], layout[2], layout[3]
    for ch in range(accel_v.shape[0]):
        row[R_ACCEL + ch] = accel_v[ch]
    for i in range(3):
        row[R_GYRO + i] = gyro_dps[i]
    row[R_ENC] = enc[0]
    row[R_ENC + 1] = enc[1]
    row[R_LOOP] = out[6]  # the array's angular acceleration, x y z
    row[R_LOOP + 1] = out[7]
    row[R_LOOP + 2] = out[8]
    row[R_LOOP + 3] = out[0]  # the azimuth rate and acceleration, the elevation's
    row[R_LOOP + 4] = out[1]
    row[R_LOOP + 5] = out[2]
    row[R_LOOP + 6] = out[3]
    row[R_LOOP + 7] = out[9]  # the encoders' angles
    row[R_LOOP + 8] = out[10]


@njit(cache=True)
def _sense(
    accel_v,
    gyro_dps,
    enc,
    status,
    bias_v,
    zero_v,
    inv_scale,
    limit,
    matrix,
    masks,
    gyro_index,
    gyro_offset,
    rpc,
    out,
    row,
    layout,
):
    """The numeric core of :meth:`InertialSensing.update` (one call per tick). ``layout``:
    :func:`kernel_layout` (record columns of the raw signals and the loop's first field, and
    the status bits of saturation and of each invalid angular-acceleration axis)."""
    ALPHA_X, ALPHA_Y, ALPHA_Z = layout[5], layout[6], layout[7]
    status = _saturation_status(accel_v, bias_v, inv_scale, limit, masks, status, layout)
    n = accel_v.shape[0]
    ax = 0.0
    ay = 0.0
    az = 0.0
    for ch in range(n):
        f = (accel_v[ch] - zero_v[ch]) * inv_scale[ch]
        ax += matrix[0, ch] * f
        ay += matrix[1, ch] * f
        az += matrix[2, ch] * f
    d = 0.017453292519943295
    wx = (gyro_dps[gyro_index[0]] - gyro_offset[0]) * d
    wy = (gyro_dps[gyro_index[1]] - gyro_offset[1]) * d
    wz = (gyro_dps[gyro_index[2]] - gyro_offset[2]) * d
    q_az = enc[0] * rpc[0]
    eps = enc[1] * rpc[1]
    se = pm.sin(eps)
    ce = pm.cos(eps)
    rate_az = ce * wz - se * wx
    acc_az = ce * az - se * ax
    # the azimuth acceleration uses x only when the elevation is away from zero
    valid_az = not ((status & ALPHA_Z) or ((status & ALPHA_X) and abs(se) > 1e-9))
    valid_el = not (status & ALPHA_Y)
    out[0] = rate_az
    out[1] = acc_az
    out[2] = wy
    out[3] = ay
    out[4] = 1.0 if valid_az else 0.0
    out[5] = 1.0 if valid_el else 0.0
    out[6] = ax
    out[7] = ay
    out[8] = az
    out[9] = q_az
    out[10] = eps
    _record_sensing(row, accel_v, gyro_dps, enc, out, layout)
    return status


@njit(cache=True)
def _sense_earlier(
    sub_accel,
    sub_gyro,
    enc,
    sub_status,
    bias_v,
    zero_v,
    inv_scale,
    limit,
    matrix,
    masks,
    gyro_index,
    gyro_offset,
    rpc,
    out,
    row,
    layout,
    meas,
    saturation_bits,
):
    """:func:`_sense` on each of the tick's earlier samples; row k of ``meas``: [rate_az,
    accel_az, rate_el, accel_el, valid_az, valid_el]. Returns their saturation bits, OR-ed."""
    bits = 0
    for k in range(sub_accel.shape[0]):
        st = _sense(
            sub_accel[k],
            sub_gyro[k],
            enc,
            sub_status[k],
            bias_v,
            zero_v,
            inv_scale,
            limit,
            matrix,
            masks,
            gyro_index,
            gyro_offset,
            rpc,
            out,
            row,
            layout,
        )
        sub_status[k] = st
        bits |= st & saturation_bits
        for i in range(6):
            meas[k, i] = out[i]
    return bits


class InertialSensing:
    def __init__(self, spec: RigFile) -> None:
        acc = spec.accelerometers
        self.array = AccelerometerArray.from_spec(acc)
        n = len(acc.channels)
        self._scale = np.array([c.scale_v_per_mps2 for c in acc.channels])
        self._bias_v = np.array([c.bias_v for c in acc.channels])
        self._offset_v = np.zeros(n)  # zeroing result, volts
        self._zero_v = self._bias_v.copy()  # bias + offset
        self._inv_scale = 1.0 / self._scale
        self._limit = g_to_mps2(acc.range_g) * acc.saturation_fraction  # m/s^2
        self._matrix = np.ascontiguousarray(self.array.matrix)
        # channels that feed each angular-acceleration axis, as a boolean mask per axis
        self._masks = np.array([np.isin(np.arange(n), self.array.affects[i]) for i in range(3)])
        self._gyro_index = np.array([spec.gyros.axes.index(a) for a in ("x", "y", "z")])
        self._gyro_offset = np.zeros(3)  # deg/s, zeroing result
        self._rpc = np.array(
            [
                rad_per_count(spec.axes.az.encoder_counts_per_rev),
                rad_per_count(spec.axes.el.encoder_counts_per_rev),
            ]
        )
        self._out = np.zeros(11)
        self._layout = kernel_layout()
        self._saturation_bits = int(
            Status.ACCEL_SATURATED
            | Status.ALPHA_X_INVALID
            | Status.ALPHA_Y_INVALID
            | Status.ALPHA_Z_INVALID
        )
        self._earlier_bits = 0
        self.earlier = np.zeros((0, 6))  # the earlier samples' measurements (update_earlier)
        self._scratch_row = np.zeros(R.N_FIELDS)
        self.alpha = (0.0, 0.0, 0.0)
        self.rate_az = self.accel_az = self.rate_el = self.accel_el = 0.0
        self.angle_az = self.angle_el = 0.0
        self.accel_valid_az = self.accel_valid_el = True

    def set_offsets(self, accel_offset_v: np.ndarray, gyro_offset_dps) -> None:
        """Zero offsets (volts per accelerometer channel, deg/s per gyro) from :class:`OffsetZeroing`."""
        self._offset_v = np.asarray(accel_offset_v, dtype=float).copy()
        self._zero_v = self._bias_v + self._offset_v
        self._gyro_offset = np.asarray(gyro_offset_dps, dtype=float).copy()

    @property
    def accel_offset_v(self) -> np.ndarray:
        return self._offset_v

    @property
    def gyro_offset_dps(self) -> list[float]:
        return self._gyro_offset.tolist()

    def update_earlier(self, s: RawSample) -> np.ndarray:
        """Convert the tick's earlier inertial samples (:attr:`RawSample.sub_accel_v`, oldest
        first) like :meth:`update`, with the tick's encoder angles; returns the preallocated
        measurements, row k = [rate_az, accel_az, rate_el, accel_el, valid_az, valid_el].
        Their validity bits go into ``s.sub_status``, their saturation bits into the tick's
        ``s.status`` after the tick's own sample is converted (which keeps its own validity)."""
        n = s.sub_accel_v.shape[0]
        if self.earlier.shape[0] != n:
            self.earlier = np.zeros((n, 6))  # once: the first sample of a new shape
        self._earlier_bits = _sense_earlier(
            s.sub_accel_v,
            s.sub_gyro_dps,
            s.encoder_counts,
            s.sub_status,
            self._bias_v,
            self._zero_v,
            self._inv_scale,
            self._limit,
            self._matrix,
            self._masks,
            self._gyro_index,
            self._gyro_offset,
            self._rpc,
            self._out,
            self._scratch_row,
            self._layout,
            self.earlier,
            self._saturation_bits,
        )
        return self.earlier

    def update(self, s: RawSample, row: np.ndarray | None = None) -> None:
        """Convert one raw sample; results in the attributes; validity flags into ``s.status``.

        With ``row`` (a record row, :mod:`hil.record.layout`) the raw signals and the results are
        written into it as well.
        """
        out = self._out
        s.status = _sense(
            s.accel_v,
            s.gyro_dps,
            s.encoder_counts,
            s.status,
            self._bias_v,
            self._zero_v,
            self._inv_scale,
            self._limit,
            self._matrix,
            self._masks,
            self._gyro_index,
            self._gyro_offset,
            self._rpc,
            out,
            self._scratch_row if row is None else row,
            self._layout,
        )
        if self._earlier_bits:
            s.status |= self._earlier_bits
            self._earlier_bits = 0
        # Python floats and bools across the kernel boundary: numpy scalars cost the pure-Python
        # controllers twice as much per operation (measured 2.8 us a step against 1.3 us)
        (
            self.rate_az,
            self.accel_az,
            self.rate_el,
            self.accel_el,
            valid_az,
            valid_el,
            ax,
            ay,
            az,
            self.angle_az,
            self.angle_el,
        ) = out.tolist()
        self.accel_valid_az = valid_az > 0.5
        self.accel_valid_el = valid_el > 0.5
        self.alpha = (ax, ay, az)


class ZeroingRefused(RuntimeError):
    """The rig moved while the offsets were being averaged."""


class OffsetZeroing:
    """Average raw accelerometer volts and gyro rates at rest (3.2.2, 4.2: drift compensation).

    ``add(sample)`` per tick while the rig is armed with zero output; ``result()`` returns
    (accelerometer offsets in volts relative to the channel bias, gyro offsets in deg/s), or
    raises :class:`ZeroingRefused` when a gyro's RMS variation or an encoder's span shows motion.
    """

    def __init__(self, spec: RigFile, n_samples: int) -> None:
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

    def slots(self, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Views of the next ``m`` samples' rows (accelerometer volts, gyro deg/s, encoder
        counts) for a compiled block to fill; :meth:`taken` counts them in."""
        i = self.count
        return self._accel[i : i + m], self._gyro[i : i + m], self._enc[i : i + m]

    def taken(self, m: int) -> None:
        self.count += m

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
                    "field zeroing.max_rate_dps). Stop the motion platform and run again."
                )
        for k, name in enumerate(("azimuth", "elevation")):
            span = counts_to_rad(np.ptp(self._enc[:n, k]), self._cpr[k])
            if span > self.max_encoder_rad:
                raise ZeroingRefused(
                    f"zeroing refused: the {name} axis moved {span / DEG:.3g} deg during zeroing "
                    f"(allowed: <= {self.max_encoder_rad / DEG:g} deg, field zeroing.max_encoder_deg)"
                )
        accel = self._accel[:n].mean(axis=0) - self._bias_v
        return (
            accel if self.accelerometers else np.zeros_like(accel),
            gyro.mean(axis=0) if self.gyros else np.zeros(3),
        )


# the kernels inline hil.portable_math's functions: their cache follows that file too
drop_if_stale(
    (_saturation_status, _record_sensing, _sense, _sense_earlier), ("hil/portable_math.py",)
)

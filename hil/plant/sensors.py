"""The sensor model's tables for the plant's kernels (:func:`hil.plant.dynamics.read_sensors`),
from a rig file: the accelerometer channels' geometry and calibration, the noise that gives the
array the rig file's covariance, the ADC, the gyros, the transport delays' fractions."""

from __future__ import annotations

import math

import numpy as np

from hil.config.rigfile import RigFile
from hil.plant import dynamics as gd
from hil.plant.model import substep_lag
from hil.units import deg2_to_rad2, g_to_mps2


def channel_noise(spec: RigFile, gain: float) -> float:
    """Per-channel noise (m/s^2) giving the array's target covariance after quantization;
    ``gain``: :func:`hil.estimation.kinematics.array_noise_gain` of the rig's array."""
    pl = spec.plant
    assert pl is not None
    target = deg2_to_rad2(pl.array_noise_var_dps2) / gain
    scale = np.mean([c.scale_v_per_mps2 for c in spec.accelerometers.channels])
    lsb = (2 * pl.adc_range_v / 2**pl.adc_bits) / scale if pl.adc_bits else 0.0
    return math.sqrt(max(target - lsb * lsb / 12.0, 0.0))


def sensor_tables(
    spec: RigFile, offset_v: np.ndarray, gain: float
) -> tuple[np.ndarray, np.ndarray]:
    """(sens, sp): per channel [position, direction, scale, bias, the unit's true offset] and the
    sensor parameters ``S_*`` (hil.plant.dynamics); ``gain`` as for :func:`channel_noise`."""
    pl = spec.plant
    assert pl is not None
    acc = spec.accelerometers
    sensors = {s.name: s for s in acc.sensors}
    sens = np.ascontiguousarray(
        np.column_stack(
            [
                np.array([sensors[c.sensor].position_m for c in acc.channels], float),
                np.array([sensors[c.sensor].direction(c.axis) for c in acc.channels], float),
                np.array([c.scale_v_per_mps2 for c in acc.channels]),
                np.array([c.bias_v for c in acc.channels]),
                offset_v,
            ]
        )
    )
    h = spec.loop.substep_s(pl.substeps_per_tick)
    sp = np.zeros(gd.N_SENSOR_PARAMS)
    sp[gd.S_NOISE] = channel_noise(spec, gain)
    sp[gd.S_RANGE] = g_to_mps2(acc.range_g)
    sp[gd.S_ADC_LSB] = 2 * pl.adc_range_v / 2**pl.adc_bits if pl.adc_bits else 0.0
    sp[gd.S_ADC_RANGE] = pl.adc_range_v
    sp[gd.S_GYRO_STD] = math.sqrt(pl.gyro_noise_var_dps2)
    sp[gd.S_GYRO_RANGE] = spec.gyros.range_dps
    sp[gd.S_GYRO_FRAC] = substep_lag(pl.gyro_delay_s, h)[1]
    sp[gd.S_ACCEL_FRAC] = substep_lag(pl.accel_delay_s, h)[1]
    return sens, sp

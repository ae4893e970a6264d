"""Output-error replay: a log's recorded commands and base motion through the software plant,
its raw signals predicted (pure computation, no I/O).

An open-loop replay of a gimbal drifts: the unbalanced elevation is an inverted pendulum (a
0.3 s time constant, Fig 3.5) and a friction error integrates twice. So the replay carries a
weak observer: a torque ``-kp e - kd e'`` on each bearing from the error between the replayed
and the recorded encoder angle, at a bandwidth (1.5 Hz) under every frequency a fit uses and
on the error low-passed at 10 Hz (the structural modes get no feedback, no damping). With
the true parameters the error is the encoders' quantization and the observer does nothing; a
wrong parameter shows as residuals in the gyro rates, the accelerometer volts and the encoder
angles, the observer absorbing only what lies under its bandwidth. Each window starts at the
recorded encoder angles and rates and runs ``warmup_s`` before its residuals count.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from hil import portable_math as pm
from hil.config.rigfile import RigFile
from hil.fit.logs import FitLog
from hil.identify.procedure_log import AT_REST
from hil.kernel_cache import drop_if_stale
from hil.plant import dynamics as gd
from hil.plant.model import BaseMotionArrays, GimbalPlant, PlantParameters, substep_lag
from hil.plant.sensors import sensor_tables
from hil.estimation.kinematics import array_noise_gain
from hil.units import counts_to_rad

OBSERVER_HZ = 1.5
OBSERVER_ZETA = 0.7
OBSERVER_FILTER_HZ = 10.0


@njit(cache=True, error_model="numpy")
def replay_ticks(
    state, p, bodies, base, table, hist, truth, iv, scratch, sens, sp, torque, enc, gains, dt,
    out_accel, out_gyro, out_q,
):  # fmt: skip
    """Ticks k = 0..n-1: the sensors now into row k, then one tick with ``torque[k]`` (the
    DAC-quantized command, N m) plus the observer's torque on each bearing: a PD (gains: kp_az,
    kd_az, kp_el, kd_el) on the error between the replayed angle and ``enc[k]``, low-passed
    twice at ``gains[4]`` of the way per tick, so that the structural modes see no feedback."""
    noise = np.zeros(gd.N_NOISE)
    accel = np.empty(out_accel.shape[1])
    gyro = np.empty(3)
    cmd = np.empty(2)
    lp = np.zeros(4)  # the error's two low-pass stages, per bearing
    a = gains[4]
    for k in range(torque.shape[0]):
        gd.read_sensors(hist, iv, sens, sp, noise, accel, gyro)
        out_accel[k] = accel
        out_gyro[k] = gyro
        for b in range(2):
            q = state[gd.ST_Q + 2 * b]
            out_q[k, b] = q
            lp[2 * b] += (q - enc[k, b] - lp[2 * b]) * a
            before = lp[2 * b + 1]
            lp[2 * b + 1] += (lp[2 * b] - before) * a
            e = lp[2 * b + 1]
            cmd[b] = torque[k, b] - gains[2 * b] * e - gains[2 * b + 1] * (e - before) / dt
        gd.advance(state, p, bodies, base, table, cmd, hist, truth, iv, scratch)


# the plant's kernels are compiled into this one: its cache follows their files
drop_if_stale((replay_ticks,), ("hil/plant/dynamics.py", "hil/portable_math.py"))


@dataclass
class LogArrays:
    """A log in the replay's form: the torques the drives got, the encoder angles and rates."""

    log: FitLog
    torque: np.ndarray  # (n, 2) N m after the output limit and the DAC
    enc: np.ndarray  # (n, 2) rad
    rate: np.ndarray  # (n, 2) rad/s, the encoder angles' central differences
    base: BaseMotionArrays

    @classmethod
    def of(cls, log: FitLog, spec: RigFile) -> LogArrays:
        torque = np.empty_like(log.volts)
        pl = spec.plant
        assert pl is not None
        lsb = 20.0 / 2**pl.dac_bits if pl.dac_bits else 0.0
        for i, a in enumerate((spec.axes.az, spec.axes.el)):
            v = np.clip(log.volts[:, i], -a.output_limit_v, a.output_limit_v)
            if lsb:
                v = np.rint(v / lsb) * lsb
            torque[:, i] = v * a.drive_gain_nm_per_v
        cpr = (spec.axes.az.encoder_counts_per_rev, spec.axes.el.encoder_counts_per_rev)
        # the count's floor quantization read at the middle of its step
        enc = np.column_stack(
            [counts_to_rad(log.encoder[:, i] + 0.5, cpr[i]) for i in range(2)]
        )  # fmt: skip
        rate = np.gradient(enc, float(log.t[1] - log.t[0]), axis=0)
        return cls(log, torque, np.ascontiguousarray(enc), np.ascontiguousarray(rate),
                   base_motion(log))  # fmt: skip


def base_motion(log: FitLog) -> BaseMotionArrays:
    """The log's commanded base motion, started when its loop started (after zeroing)."""
    data = json.loads(log.profile_json)
    if data.get("kind") == AT_REST:
        return BaseMotionArrays([])
    from hil.profiles.loader import parse_profile

    return parse_profile(data, log.path).base_arrays().delayed(log.start_s)


class PlantModel:
    """The software plant of one candidate rig file, ready to replay windows of logs."""

    def __init__(self, spec: RigFile) -> None:
        self.spec = spec
        self.params = PlantParameters(spec)
        pl = spec.plant
        assert pl is not None
        self.substeps = pl.substeps_per_tick
        self.period = spec.loop.period_s
        h = self.period / self.substeps
        self.lags = (substep_lag(pl.gyro_delay_s, h)[0], substep_lag(pl.accel_delay_s, h)[0])
        n = len(spec.accelerometers.channels)
        gain = array_noise_gain(spec.accelerometers)
        self.sens, self.sp = sensor_tables(spec, np.zeros(n), gain)
        self.sp[gd.S_ADC_LSB] = 0.0  # predicted volts unquantized: a smooth cost
        self.gyro_axes = ["xyz".index(a) for a in spec.gyros.axes]

    def replay(
        self, arrays: LogArrays, k0: int, k1: int, gains: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(accel_v, gyro_dps, bearing angles) predicted for ticks k0..k1-1, the plant started
        at tick k0's recorded encoder angles and rates."""
        log = arrays.log
        plant = GimbalPlant(
            self.params, arrays.base, self.substeps, self.period, max(self.lags) + 3,
            (float(arrays.enc[k0, 0]), float(arrays.enc[k0, 1])),
        )  # fmt: skip
        st = plant.state
        st[gd.ST_T] = log.t[k0]
        for b in range(2):
            r = float(arrays.rate[k0, b]) if k0 > 0 else 0.0  # a log starts at rest
            st[gd.ST_QD + 2 * b] = r
            st[gd.ST_STUCK + b] = 1.0 if abs(r) < 1e-5 else 0.0
            st[gd.ST_TM + b] = arrays.torque[k0 - 1, b] if k0 > 0 else 0.0
        iv = plant.iv
        iv[gd.I_GLAG], iv[gd.I_ALAG] = self.lags
        iv[gd.I_GAX : gd.I_GAX + 3] = self.gyro_axes
        n = k1 - k0
        accel = np.empty((n, self.sens.shape[0]))
        gyro = np.empty((n, 3))
        q = np.empty((n, 2))
        replay_ticks(
            st, plant.p, self.params.bodies, plant.base_packed, plant.base_table, plant.hist,
            plant.truth, iv, plant.scratch, self.sens, self.sp, arrays.torque[k0:k1],
            arrays.enc[k0:k1], gains, self.period, accel, gyro, q,
        )  # fmt: skip
        return accel, gyro, q


def observer_gains(spec: RigFile) -> np.ndarray:
    """kp, kd per bearing (a PD at :data:`OBSERVER_HZ` on the rig file's inertias), and the
    error filter's gain per tick."""
    w = 2 * math.pi * OBSERVER_HZ
    out = []
    for a in (spec.axes.az, spec.axes.el):
        out += [a.inertia_kgm2 * w * w, 2 * OBSERVER_ZETA * a.inertia_kgm2 * w]
    out.append(1.0 - pm.exp(-2 * math.pi * OBSERVER_FILTER_HZ * spec.loop.period_s))
    return np.array(out)

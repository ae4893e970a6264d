"""The software plant as a rig: :class:`SimulatedRig` satisfies :class:`hil.rig.Rig`.

Physics is :mod:`hil.plant` (pure); this adapter adds what hardware adds at its edges and
produces what hardware produces: twelve accelerometer voltages from the rigid-body kinematics of
the array (eq. 2.10, gravity included) with per-channel noise, range and calibration; three gyro
rates in deg/s with the thesis's noise (0.0054 (deg/s)^2) and delay (1.5 ms, 3.3.4); encoder
counts quantized at the rig file's resolution; the +-10 V drive inputs converted to torque by the
drive gain. It owns a virtual clock: each tick advances the physics by one period, so a run is
tick for tick what real time would give, and a seed makes it reproducible bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from hil.kinematics import specific_force
from hil.plant import make_plant
from hil.rig import GroundTruth, RawSample, RigLifecycle, RigState, Status, VirtualClock
from hil.rigfile import RigFile
from hil.units import deg_to_rad, g_to_mps2, rad_to_counts, rad_to_deg, volts_to_torque

_AXIS = {"x": 0, "y": 1, "z": 2}


class SimulatedRig(RigLifecycle):
    def __init__(self, spec: RigFile, base_motion, seed: int) -> None:
        super().__init__()
        plant_spec = spec.plant
        period = 1.0 / spec.loop.rate_hz
        self.period = period
        h = period / plant_spec.substeps_per_tick
        self._gyro_lag = int(round(plant_spec.gyro_delay_s / h))
        self._accel_lag = int(round(plant_spec.accel_delay_s / h))
        self.plant = make_plant(spec.axes, base_motion, plant_spec.substeps_per_tick,
                                plant_spec.gravity_mps2,
                                max(self._gyro_lag, self._accel_lag) + 1,
                                (deg_to_rad(plant_spec.initial_az_deg),
                                 deg_to_rad(plant_spec.initial_el_deg)))
        self.tick_source = VirtualClock(period, self._advance)
        self.ground_truth = GroundTruth()
        self.seed = seed
        self._rng = np.random.default_rng(seed)
        self._noise = np.zeros(15)
        acc = spec.accelerometers
        positions = {s.name: tuple(s.position_m) for s in acc.sensors}
        self._sensor_positions = [positions[s.name] for s in acc.sensors]
        sensor_index = {s.name: i for i, s in enumerate(acc.sensors)}
        by_name = {s.name: s for s in acc.sensors}
        self._channels = [(sensor_index[c.sensor], by_name[c.sensor].direction(c.axis),
                           c.scale_v_per_mps2, c.bias_v) for c in acc.channels]
        self._accel_range = g_to_mps2(acc.range_g)
        self._accel_sigma = plant_spec.accel_noise_std_mps2
        self._gyro_axes = [_AXIS[a] for a in spec.gyros.axes]
        self._gyro_sigma_dps = math.sqrt(plant_spec.gyro_noise_var_dps2)
        self._gyro_range = spec.gyros.range_dps
        self._cpr_az = spec.axes.az.encoder_counts_per_rev
        self._cpr_el = spec.axes.el.encoder_counts_per_rev
        self._gain_az = spec.axes.az.drive_gain_nm_per_v
        self._gain_el = spec.axes.el.drive_gain_nm_per_v
        self._limit_az = spec.axes.az.output_limit_v
        self._limit_el = spec.axes.el.output_limit_v
        self._motion = [0.0] * 9
        self._forces = [0.0] * 12
        self._tick = 0
        self._torque_az = 0.0
        self._torque_el = 0.0
        self.clipped = 0
        self.last_volts = (0.0, 0.0)
        self.saturate_channel = -1  # fault toggle: index of an accelerometer channel pinned at range

    # lifecycle -------------------------------------------------------------------------------
    def arm(self) -> None:
        self._enter_armed()
        self._set_output(0.0, 0.0)
        self.tick_source.start()

    def activate(self) -> None:
        self._enter_active()

    def safe(self) -> None:
        self._set_output(0.0, 0.0)
        self._enter_safe()

    def close(self) -> None:
        self._set_output(0.0, 0.0)
        self._enter_closed()

    # I/O -------------------------------------------------------------------------------------
    def write(self, az_volts: float, el_volts: float) -> None:
        if self.state is not RigState.ACTIVE:
            az_volts = el_volts = 0.0
        self._set_output(az_volts, el_volts)

    def _set_output(self, az_volts: float, el_volts: float) -> None:
        la, le = self._limit_az, self._limit_el
        if az_volts > la or az_volts < -la or el_volts > le or el_volts < -le:
            self.clipped += 1
            az_volts = max(-la, min(la, az_volts))
            el_volts = max(-le, min(le, el_volts))
        self.last_volts = (az_volts, el_volts)
        self._torque_az = volts_to_torque(az_volts, self._gain_az)
        self._torque_el = volts_to_torque(el_volts, self._gain_el)

    def _advance(self) -> None:
        self.plant.advance(self.period, self._torque_az, self._torque_el)
        self._tick += 1

    def read(self, sample: RawSample) -> None:
        plant = self.plant
        noise = self._noise
        self._rng.standard_normal(out=noise)
        status = 0
        m = self._motion
        # gyros: body rate as of the gyro delay
        plant.body_motion(self._gyro_lag, m)
        sig = self._gyro_sigma_dps
        rng_g = self._gyro_range
        gyro = sample.gyro_dps
        for i, axis in enumerate(self._gyro_axes):
            value = rad_to_deg(m[axis]) + sig * noise[12 + i]
            if value > rng_g or value < -rng_g:
                status |= Status.GYRO_SATURATED
                value = rng_g if value > 0 else -rng_g
            gyro[i] = value
        # accelerometers: specific force at each sensor (eq. 2.10) as of the accelerometer delay
        plant.body_motion(self._accel_lag, m)
        w = (m[0], m[1], m[2])
        a = (m[3], m[4], m[5])
        f0 = (m[6], m[7], m[8])
        forces = self._forces
        for k, r in enumerate(self._sensor_positions):
            fx, fy, fz = specific_force(w, a, f0, r)
            forces[3 * k] = fx
            forces[3 * k + 1] = fy
            forces[3 * k + 2] = fz
        sigma = self._accel_sigma
        rng_a = self._accel_range
        volts = sample.accel_v
        for i, (sensor, direction, scale, bias) in enumerate(self._channels):
            fx, fy, fz = forces[3 * sensor], forces[3 * sensor + 1], forces[3 * sensor + 2]
            f = direction[0] * fx + direction[1] * fy + direction[2] * fz + sigma * noise[i]
            if i == self.saturate_channel:
                f = rng_a  # fault toggle: the channel pinned at its positive range
            # the sensor's output ends at its range (the loop detects saturation from the value)
            f = rng_a if f > rng_a else (-rng_a if f < -rng_a else f)
            volts[i] = bias + scale * f
        # encoders: relative angles now
        enc = sample.encoder_counts
        enc[0] = rad_to_counts(plant.az.q, self._cpr_az)
        enc[1] = rad_to_counts(plant.el.q, self._cpr_el)
        sample.t = self._tick * self.period
        sample.tick = self._tick
        sample.status = int(status)
        truth = self.ground_truth
        truth.angle[0] = plant.az.angle
        truth.angle[1] = plant.el.angle
        truth.rate[0] = plant.az.rate
        truth.rate[1] = plant.el.rate


def build_simulated_rig(spec: RigFile, base_motion, seed: int) -> SimulatedRig:
    """Entry point ``hil.rigs: simulated`` (see pyproject.toml)."""
    return SimulatedRig(spec, base_motion, seed)

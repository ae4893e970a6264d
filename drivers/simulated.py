"""The software plant as a rig: :class:`SimulatedRig` satisfies :class:`hil.rig.interface.Rig`.

Physics is :mod:`hil.plant.model` / :mod:`hil.plant.dynamics` (pure, numba); this adapter adds what
hardware adds at its edges and produces what hardware produces: the +-10 V drive inputs
quantized by a 16-bit DAC and turned into torque by the drive gain; twelve accelerometer voltages
from the rigid-body kinematics of the array (eq. 2.10 with gravity, centripetal and tangential
terms) with true per-channel offsets, noise, +-5 g range and 16-bit ADC quantization; three gyro
rates in deg/s with the thesis's noise, bandwidth and delay and their range; encoder counts at
the rig file's resolution. It owns a virtual clock: each tick advances the physics by one
period, so a run is tick for tick what real time would give, and a seed makes it reproducible
bit for bit. Faults (:mod:`hil.config.faults`) are applied at this edge, as hardware would show them.
"""

from __future__ import annotations

import math
import time

import numpy as np

from hil.config.faults import FaultPlan
from hil.plant import dynamics as gd
from hil.plant.model import BaseMotionArrays, GimbalPlant, PlantParameters, substep_lag
from hil.plant.sensors import sensor_tables
from hil.estimation.kinematics import array_noise_gain
from hil.rig.interface import (
    BatchSource,
    GroundTruth,
    RawSample,
    RigLifecycle,
    RigState,
    Status,
    VirtualClock,
    WallClock,
)
from hil.config.rigfile import RigFile, samples_per_tick
from hil.units import (
    deg_to_rad,
    g_to_mps2,
    rad_to_counts,
    volts_to_torque,
)

MAX_EXTRA_DELAY_S = 0.04
_CLIPPED = int(Status.OUTPUT_CLIPPED)
_BATCHED_EDGES = ("read", "write", "_advance", "_set_output", "_draw_noise", "_sample_earlier")
_SAMPLE_FAULTS = ("nan_value", "encoder_jump", "driver_exception", "compute_stall")


class SimulatedRig(RigLifecycle):
    def __init__(
        self,
        spec: RigFile,
        base: BaseMotionArrays,
        seed: int,
        faults: FaultPlan | None = None,
        loop_start_s: float = 0.0,
        realtime: bool = False,
    ) -> None:
        super().__init__()
        pl = spec.plant
        period = spec.loop.period_s
        self.period = period
        h = period / pl.substeps_per_tick
        self._h = h
        # whole substeps of the history, and the fraction of one more (interpolated)
        self._gyro_lag, self._gyro_frac = substep_lag(pl.gyro_delay_s, h)
        self._accel_lag, self._accel_frac = substep_lag(pl.accel_delay_s, h)
        history = max(self._gyro_lag, self._accel_lag) + int(MAX_EXTRA_DELAY_S / h) + 2
        self.plant = GimbalPlant(
            PlantParameters(spec),
            base,
            pl.substeps_per_tick,
            period,
            history,
            (deg_to_rad(pl.initial_az_deg), deg_to_rad(pl.initial_el_deg)),
        )
        self.tick_source = (
            WallClock(period, self._advance, spec.loop.realtime.spin_us * 1e-6)
            if realtime
            else VirtualClock(period, self._advance)
        )
        self._realtime = realtime
        self._planned_t0 = float(self.plant.p[gd.P_T0])
        if realtime:  # the base stays still until the loop is activated (see activate)
            self.plant.p[gd.P_T0] = 1e18
        self.ground_truth = GroundTruth()
        self.seed = seed
        self._rng = np.random.default_rng(seed)
        self._noise = np.zeros(gd.N_NOISE)
        n = len(spec.accelerometers.channels)
        self._sens, self._sp = self._sensor_tables(spec)
        iv = self.plant.iv
        iv[gd.I_GLAG] = self._gyro_lag
        iv[gd.I_ALAG] = self._accel_lag
        iv[gd.I_GAX : gd.I_GAX + 3] = ["xyz".index(a) for a in spec.gyros.axes]
        self._accel_buf = np.zeros(n)
        self._gyro_buf = np.zeros(3)
        self._status = 0
        # the tick's earlier inertial samples (estimator.rate_hz > loop.rate_hz), oldest first
        self._per_tick = samples_per_tick(spec)
        self._sub_every = pl.substeps_per_tick // self._per_tick  # substeps between samples
        self._sub_accel = np.zeros((self._per_tick - 1, n))
        self._sub_gyro = np.zeros((self._per_tick - 1, 3))
        self._sub_status = np.zeros(self._per_tick - 1, dtype=np.int64)
        self._sub_noise = np.zeros((self._per_tick - 1, gd.N_NOISE))
        self._iv_scratch = np.zeros_like(self.plant.iv)
        self._cpr_az = spec.axes.az.encoder_counts_per_rev
        self._cpr_el = spec.axes.el.encoder_counts_per_rev
        self._gain = (spec.axes.az.drive_gain_nm_per_v, spec.axes.el.drive_gain_nm_per_v)
        self._limit = (spec.axes.az.output_limit_v, spec.axes.el.output_limit_v)
        self._dac_lsb = 20.0 / 2**pl.dac_bits if pl.dac_bits else 0.0
        self._tick = 0
        self._torque = [0.0, 0.0]
        self.clipped = 0
        self._clip_status = 0
        self.last_volts = (0.0, 0.0)
        self.faults = faults.faults if faults else []
        self._loop_start_s = loop_start_s  # fault times are loop times
        self._t_last_read = -math.inf  # the previous read's loop time (faults it passed over)
        self._stuck_value: dict[int, float] = {}
        self._frame_lost = False
        self._extra_torque = [0.0, 0.0]

    def _sensor_tables(self, spec: RigFile) -> tuple[np.ndarray, np.ndarray]:
        """The kernels' sensor tables (hil.plant.sensors), with this unit's true channel
        offsets drawn now from the seed."""
        acc = spec.accelerometers
        n = len(acc.channels)
        self._scale = np.array([c.scale_v_per_mps2 for c in acc.channels])
        self._bias_v = np.array([c.bias_v for c in acc.channels])
        # true offsets of this unit (what zeroing removes), drawn once from the seed
        self._offset_v = self._rng.standard_normal(n) * spec.plant.accel_offset_std_v
        self._accel_range = g_to_mps2(acc.range_g)
        return sensor_tables(spec, self._offset_v, array_noise_gain(acc))

    # lifecycle -------------------------------------------------------------------------------
    def _warm_up(self) -> None:
        """Load the compiled kernels before the wall clock starts (a first call loads them from
        numba's cache, tens of ms, which would otherwise be skipped ticks at the start)."""
        pl = self.plant
        gd.tick(
            pl.state.copy(),
            pl.p,
            pl.params.bodies,
            pl.base_packed,
            pl.base_table,
            pl.cmd.copy(),
            pl.hist.copy(),
            pl.truth.copy(),
            pl.iv.copy(),
            pl.scratch.copy(),
            self._sens,
            self._sp,
            self._noise.copy(),
            self._accel_buf.copy(),
            self._gyro_buf.copy(),
        )

    def arm(self) -> None:
        if self._realtime:
            self._warm_up()
        self._enter_armed()
        self._set_output(0.0, 0.0)
        self.tick_source.start()
        self._sample_now()  # tick 0 reads the initial state

    def activate(self) -> None:
        self._enter_active()
        if self._realtime:
            # on the wall clock, ticks skipped before the loop started (zeroing under load)
            # must not eat into the run: the base and the fault plan start from activation
            late = max(0.0, self._tick * self.period - self._loop_start_s)
            self._loop_start_s += late
            self.plant.p[gd.P_T0] = self._planned_t0 + late
        self._t_last_read = -math.inf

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
        la, le = self._limit
        if az_volts > la or az_volts < -la or el_volts > le or el_volts < -le:
            self.clipped += 1
            self._clip_status = _CLIPPED  # reported with the next sample
            az_volts = max(-la, min(la, az_volts))
            el_volts = max(-le, min(le, el_volts))
        lsb = self._dac_lsb
        if lsb:
            az_volts = round(az_volts / lsb) * lsb
            el_volts = round(el_volts / lsb) * lsb
        self.last_volts = (az_volts, el_volts)
        self._torque[0] = volts_to_torque(az_volts, self._gain[0])
        self._torque[1] = volts_to_torque(el_volts, self._gain[1])

    def _draw_noise(self) -> None:
        noise = self._noise
        self._rng.standard_normal(out=noise)
        iv = self.plant.iv
        iv[gd.I_GLAG] = self._gyro_lag
        iv[gd.I_ALAG] = self._accel_lag
        self._frame_lost = False
        self._extra_torque[0] = self._extra_torque[1] = 0.0
        if self.faults:
            self._faults_before(self._tick * self.period - self._loop_start_s, noise, iv)

    def _sample_now(self) -> None:
        self._draw_noise()
        self._status = gd.read_sensors(
            self.plant.hist,
            self.plant.iv,
            self._sens,
            self._sp,
            self._noise,
            self._accel_buf,
            self._gyro_buf,
        )
        if self._per_tick > 1:
            self._sample_earlier()

    def _sample_earlier(self) -> None:
        """The tick's earlier inertial samples, one filter step apart: the same delayed
        history read that many substeps further back, each with noise of its own (a noise
        burst scales it as it does the tick's own sample's)."""
        noise = self._sub_noise
        self._rng.standard_normal(out=noise)
        if self.faults:
            t = self._tick * self.period - self._loop_start_s
            for f in self.faults:
                if f.kind == "noise_burst" and f.active(t):
                    if f.signal == "accel":
                        noise[:, :12] *= f.factor
                    else:
                        noise[:, 12:] *= f.factor
        pl = self.plant
        gd.read_earlier(
            pl.hist,
            pl.iv,
            self._iv_scratch,
            self._sub_every,
            self._sens,
            self._sp,
            noise,
            self._sub_accel,
            self._sub_gyro,
            self._sub_status,
        )

    def _advance(self) -> None:
        """One tick of physics with the held command, then the sensors at its end."""
        self._tick += 1
        self._draw_noise()
        pl = self.plant
        pl.cmd[0] = self._torque[0] + self._extra_torque[0]
        pl.cmd[1] = self._torque[1] + self._extra_torque[1]
        self._status = gd.tick(
            pl.state,
            pl.p,
            pl.params.bodies,
            pl.base_packed,
            pl.base_table,
            pl.cmd,
            pl.hist,
            pl.truth,
            pl.iv,
            pl.scratch,
            self._sens,
            self._sp,
            self._noise,
            self._accel_buf,
            self._gyro_buf,
        )
        if self._per_tick > 1:
            self._sample_earlier()

    def _encoder_counts(self) -> tuple[int, int]:
        """The encoders' readings of the bearings' relative angles now."""
        q = self.plant.state
        return rad_to_counts(float(q[1]), self._cpr_az), rad_to_counts(float(q[3]), self._cpr_el)

    def read(self, sample: RawSample) -> None:
        status = self._status | self._clip_status
        self._clip_status = 0
        sample.accel_v[:] = self._accel_buf
        enc = sample.encoder_counts
        earlier = self._per_tick > 1 and sample.per_tick == self._per_tick
        if earlier:
            sample.sub_accel_v[:] = self._sub_accel
            sample.sub_status[:] = self._sub_status
        if self._frame_lost:
            status |= Status.GYRO_STALE | Status.ENCODER_STALE  # last frame's values stay
            if earlier:
                sample.sub_gyro_dps[:] = sample.gyro_dps
        else:
            if earlier:
                sample.sub_gyro_dps[:] = self._sub_gyro
            sample.gyro_dps[:] = self._gyro_buf
            enc[0], enc[1] = self._encoder_counts()
        t = self._tick * self.period
        if self.faults:
            t_loop = t - self._loop_start_s
            self._faults_after(self._t_last_read, t_loop, sample)
            self._t_last_read = t_loop
        sample.t = t
        sample.tick = self._tick
        sample.status = int(status)
        truth, tr = self.ground_truth, self.plant.truth
        truth.angle[0] = tr[0]
        truth.angle[1] = tr[1]
        truth.rate[0] = tr[2]
        truth.rate[1] = tr[3]

    # batches ---------------------------------------------------------------------------------
    def batch_source(self) -> BatchSource | None:
        """The plant as arrays for the batched virtual-time loop; None on the wall clock, and
        for a subclass that changes an edge (its own read, write or physics step: the block
        would not run it)."""
        cls = type(self)
        changed = any(
            getattr(cls, name) is not getattr(SimulatedRig, name) for name in _BATCHED_EDGES
        )
        return None if self._realtime or changed else SimulatedBatch(self)

    @property
    def inertial_samples_per_tick(self) -> int:
        return self._per_tick

    def block_arrays(self) -> tuple:
        """The plant's and the sensors' arrays in the order :func:`hil.loop.batch.run_block`
        takes them (shared: a block steps them in place)."""
        pl = self.plant
        return (
            pl.state, pl.p, pl.params.bodies, pl.base_packed, pl.base_table, pl.cmd, pl.hist,
            pl.truth, pl.iv, pl.scratch, self._sens, self._sp, self._accel_buf, self._gyro_buf,
            self._iv_scratch, self._sub_accel, self._sub_gyro, self._sub_status,
        )  # fmt: skip

    def block_edges(self) -> np.ndarray:
        """The edges' constants for a block: period, output limits, DAC step, drive gains,
        encoder counts a turn, sensor lags, samples a tick, substeps between them, the clip
        flag."""
        return np.array([
            self.period, self._limit[0], self._limit[1], self._dac_lsb, self._gain[0],
            self._gain[1], float(self._cpr_az), float(self._cpr_el), float(self._gyro_lag),
            float(self._accel_lag), float(self._per_tick), float(self._sub_every),
            float(_CLIPPED),
        ])  # fmt: skip

    def save_edges(self, es: np.ndarray) -> None:
        """The edges' state into ``es``: tick, held torques, clip flag, clip count, last volts,
        the last sample's status."""
        es[0] = self._tick
        es[1], es[2] = self._torque
        es[3] = self._clip_status
        es[4] = self.clipped
        es[5], es[6] = self.last_volts
        es[7] = self._status

    def load_edges(self, es: np.ndarray, ticks: int) -> None:
        """The edges' state back from a block of ``ticks`` ticks (:meth:`save_edges`'s
        layout), with the ground truth and the fault plan's last read time."""
        self._tick = int(es[0])
        self._torque[0], self._torque[1] = float(es[1]), float(es[2])
        self._clip_status = int(es[3])
        self.clipped = int(es[4])
        self.last_volts = (float(es[5]), float(es[6]))
        self._status = int(es[7])
        tr, truth = self.plant.truth, self.ground_truth
        truth.angle[0], truth.angle[1] = tr[0], tr[1]
        truth.rate[0], truth.rate[1] = tr[2], tr[3]
        if self.faults and ticks:
            self._t_last_read = self._tick * self.period - self._loop_start_s

    @property
    def random_state(self) -> dict:
        """The noise stream's state (numpy's bit-generator state)."""
        return self._rng.bit_generator.state

    @random_state.setter
    def random_state(self, state: dict) -> None:
        self._rng.bit_generator.state = state

    def draw_standard_normal(self, out: np.ndarray) -> None:
        """Fill ``out`` from the noise stream, in order."""
        self._rng.standard_normal(out=out)

    def fault_free_ticks(self, n: int) -> int:
        """How many of the next ``n`` ticks are at least two periods from every fault window
        (their loop times and the read before them): those need nothing but the kernels."""
        if not self.faults:
            return n
        period = self.period
        t_next = (self._tick + 1) * period - self._loop_start_s
        for f in self.faults:
            lo = f.start_s - 2 * period
            hi = math.inf if f.end_s is None else f.end_s + 2 * period
            if t_next - period >= hi:
                continue  # passed
            if t_next >= lo:
                return 0
            n = min(n, int((lo - t_next) / period))
        return max(n, 0)

    # faults ----------------------------------------------------------------------------------
    def _faults_before(self, t: float, noise: np.ndarray, iv: np.ndarray) -> None:
        for f in self.faults:
            if not f.active(t):
                continue
            if f.kind == "noise_burst":
                if f.signal == "accel":
                    noise[:12] *= f.factor
                else:
                    noise[12:] *= f.factor
            elif f.kind == "delay_step":
                extra = int(round(f.delay_s / self._h))
                iv[gd.I_GLAG] += extra
                iv[gd.I_ALAG] += extra
            elif f.kind == "gyro_frame_loss":
                self._frame_lost = True
            elif f.kind == "disturbance_torque":
                self._extra_torque[0 if f.axis == "az" else 1] += f.torque_nm

    def _faults_after(self, t_prev: float, t: float, sample: RawSample) -> None:
        for f in self.faults:
            if f.kind in _SAMPLE_FAULTS and f.due(t_prev, t):
                if f.kind == "nan_value":
                    sample.gyro_dps[f.channel] = math.nan
                elif f.kind == "encoder_jump":
                    i = 0 if f.axis == "az" else 1
                    cpr = self._cpr_az if i == 0 else self._cpr_el
                    sample.encoder_counts[i] += int(round(f.offset_deg / 360.0 * cpr))
                elif f.kind == "driver_exception":
                    raise OSError("simulated driver failure (fault plan: driver_exception)")
                elif f.kind == "compute_stall":
                    end = time.perf_counter() + f.stall_s
                    while time.perf_counter() < end:
                        pass
                continue
        earlier = sample.sub_accel_v if sample.per_tick == self._per_tick else None
        for f in self.faults:
            if f.kind not in ("channel_stuck", "channel_dropped", "channel_saturated"):
                continue
            ch = f.channel
            if not f.active(t):
                self._stuck_value.pop(id(f), None)
                continue
            if earlier is not None:
                for k in range(earlier.shape[0]):  # oldest first: a stuck value is the first seen
                    earlier[k, ch] = self._faulty_channel(f, float(earlier[k, ch]))
            sample.accel_v[ch] = self._faulty_channel(f, float(sample.accel_v[ch]))

    def _faulty_channel(self, f, value: float) -> float:
        """One accelerometer channel's voltage under an active channel fault."""
        ch = f.channel
        if f.kind == "channel_stuck":
            return self._stuck_value.setdefault(id(f), value)
        if f.kind == "channel_dropped":
            return 0.0
        return self._bias_v[ch] + self._offset_v[ch] + self._scale[ch] * self._accel_range


class SimulatedBatch:
    """:class:`SimulatedRig` as a :class:`hil.rig.interface.BatchSource`: its arrays, shared
    in place, and its Python-side state (tick, held torques, clip flag and count, last volts,
    the random stream) taken out before a block and put back after, through the rig's own
    block methods."""

    def __init__(self, rig: SimulatedRig, block: int = 1000) -> None:
        self.rig = rig
        self.arrays = rig.block_arrays()
        self.edge_params = rig.block_edges()
        self.edge_state = np.zeros(8)
        per = rig.inertial_samples_per_tick
        self.noise = np.zeros((block, gd.N_NOISE))
        self.sub_noise = np.zeros((block, max(per - 1, 1), gd.N_NOISE))
        self._draws = np.zeros((block, per * gd.N_NOISE))
        self._per_tick = per
        self._random: dict | None = None
        self._n = 0

    def prepare(self, n: int) -> int:
        rig = self.rig
        n = rig.fault_free_ticks(min(n, self.noise.shape[0]))
        if n <= 0:
            return 0
        self._random = rig.random_state
        self._draw(n)
        rig.save_edges(self.edge_state)
        self._n = n
        return n

    def _draw(self, n: int) -> None:
        """The noise of ``n`` ticks in the order the tick path draws it: each tick's own sample,
        then its earlier samples' (one stream: the same numbers as n draws one by one)."""
        d = self._draws[:n]
        self.rig.draw_standard_normal(d)
        k = gd.N_NOISE
        self.noise[:n] = d[:, :k]
        if self._per_tick > 1:
            self.sub_noise[:n] = d[:, k:].reshape(n, self._per_tick - 1, k)

    def commit(self, m: int) -> None:
        rig = self.rig
        if m < self._n and self._random is not None:  # stopped early: undone ticks' noise back
            rig.random_state = self._random
            if m:
                self._draw(m)
        rig.load_edges(self.edge_state, m)

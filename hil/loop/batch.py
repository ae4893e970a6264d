"""Blocks of virtual-time ticks in one compiled call: the plant, its sensors and edges, the
sensing, the filters, the controllers, the safety check and the record row of up to a block's
ticks, with no return to Python between them.

A virtual-time run has no deadline to wait for, so the scheduler (:mod:`hil.loop.scheduler`)
hands whole blocks to :func:`run_block` and pushes their rows to the stream at once. The block
calls the kernels the tick-by-tick path calls (:mod:`hil.plant.dynamics`,
:mod:`hil.estimation.sensing`, :mod:`hil.estimation.kalman`, :mod:`hil.control.kernels`,
:func:`hil.loop.safety.check_kernel`) and does the few operations of the Python layers between
them (the rig's edges: DAC clip and quantization, drive gain, encoder counts; the loop's
integrals and row) in the same order, so the rows are the same bytes (tests/test_batched_ticks.py
runs both paths). A block ends early at a safety trip or a NaN command (the scheduler then
handles that tick as the tick path would); what a block cannot decide alone (a fault window,
the stop flag) is decided between blocks.
"""

from __future__ import annotations


import numpy as np
from numba import njit
from numba.extending import register_jitable

from hil.control.kernels import step as controller_step
from hil.estimation.kalman import _fused_step, _fused_steps
from hil.estimation.sensing import _sense, _sense_earlier
from hil.loop.safety import check_kernel
from hil.plant import dynamics as gd
from hil.record import layout as R
from hil.kernel_cache import drop_if_stale
from hil.units import rad_to_counts, torque_to_volts, volts_to_torque

for _edge in (rad_to_counts, torque_to_volts, volts_to_torque):
    register_jitable(_edge)  # the units' one place, compiled into the blocks as it is
DEPENDS = (
    "hil/plant/dynamics.py",
    "hil/estimation/sensing.py",
    "hil/estimation/kalman.py",
    "hil/control/kernels.py",
    "hil/loop/safety.py",
    "hil/units.py",
    "hil/portable_math.py",
)
"""The files whose kernels the blocks call (:func:`hil.kernel_cache.drop_if_stale`)."""

NAN_COMMAND = 100
"""The code :func:`run_block` returns for a NaN torque command (the safety codes are 1-7)."""

# the record columns the block writes itself (passed in: numba caches a kernel on its own file)
_COLUMNS = np.array([R.T, R.STATUS, R.FUSED0, R.TRUTH0], dtype=np.int64)


@njit(cache=True, error_model="numpy")
def _advance(arrays, ep, es, noise, sub_noise, k):
    """The rig's ``_advance``: one tick of physics with the held command, the sensors at its end
    (and the tick's earlier samples), the noise drawn for tick ``k`` of the block."""
    (state, p, bodies, base, table, cmd, hist, truth, iv, scratch, sens, sp, accel_buf,
     gyro_buf, iv_scratch, sub_accel, sub_gyro, sub_status) = arrays  # fmt: skip
    es[0] += 1.0
    iv[gd.I_GLAG] = int(ep[8])
    iv[gd.I_ALAG] = int(ep[9])
    cmd[0] = es[1] + 0.0  # the fault plan's extra torque is 0 in a block
    cmd[1] = es[2] + 0.0
    es[7] = gd.tick(
        state, p, bodies, base, table, cmd, hist, truth, iv, scratch, sens, sp, noise[k],
        accel_buf, gyro_buf,
    )  # fmt: skip
    if int(ep[10]) > 1:
        gd.read_earlier(
            hist, iv, iv_scratch, int(ep[11]), sens, sp, sub_noise[k], sub_accel, sub_gyro,
            sub_status,
        )  # fmt: skip


@njit(cache=True, error_model="numpy")
def _write(ep, es, v_az, v_el):
    """The rig's ``write``: clip to the output limits (flagged with the next sample), the DAC's
    quantization, the drive gain."""
    la, le = ep[1], ep[2]
    if v_az > la or v_az < -la or v_el > le or v_el < -le:
        es[4] += 1.0
        es[3] = ep[12]
        v_az = max(-la, min(la, v_az))
        v_el = max(-le, min(le, v_el))
    lsb = ep[3]
    if lsb:
        v_az = np.rint(v_az / lsb) * lsb
        v_el = np.rint(v_el / lsb) * lsb
    es[5] = v_az
    es[6] = v_el
    es[1] = volts_to_torque(v_az, ep[4])
    es[2] = volts_to_torque(v_el, ep[5])


@njit(cache=True, error_model="numpy")
def _sense_tick(arrays, ep, es, sensing, scratch, kf_az, kf_el, row):
    """The rig's ``read`` and the sensing of the loop's ``step``: the sample's status, the
    encoder counts, the earlier samples through the filters, the tick's own sample into the row.
    Returns the sample's status."""
    accel_buf, gyro_buf, sub_accel, sub_gyro, sub_status = (
        arrays[12], arrays[13], arrays[15], arrays[16], arrays[17]
    )  # fmt: skip
    (bias_v, zero_v, inv_scale, limit, matrix, masks, gyro_index, gyro_offset, rpc,
     layout, sat_bits) = sensing  # fmt: skip
    enc, out, srow, meas, s_sub_status = scratch
    status = int(es[7]) | int(es[3])
    es[3] = 0.0
    q = arrays[0]
    enc[0] = rad_to_counts(q[1], ep[6])
    enc[1] = rad_to_counts(q[3], ep[7])
    bits = 0
    if int(ep[10]) > 1:
        for i in range(sub_status.shape[0]):
            s_sub_status[i] = sub_status[i]
        bits = _sense_earlier(
            sub_accel, sub_gyro, enc, s_sub_status, bias_v, zero_v, inv_scale, limit, matrix,
            masks, gyro_index, gyro_offset, rpc, out, srow, layout, meas, sat_bits,
        )  # fmt: skip
        _fused_steps(kf_az, meas, 0, 1, 4)
        _fused_steps(kf_el, meas, 2, 3, 5)
    status = _sense(
        accel_buf, gyro_buf, enc, status, bias_v, zero_v, inv_scale, limit, matrix, masks,
        gyro_index, gyro_offset, rpc, out, row, layout,
    )  # fmt: skip
    if bits:
        status |= bits
    return status


@njit(cache=True, error_model="numpy")
def _control(ls, ctl, kf_az, kf_el, out, row, col, t, status):
    """The loop's ``step`` after the sensing: the filters' tick steps, the stabilization errors
    (3.5), the controllers, the commands in volts, the loop's row fields."""
    dt, g_az, g_el, ref_az, ref_el = ls[4], ls[5], ls[6], ls[7], ls[8]
    p_az, s_az, p_el, s_el = ctl
    rate_az, acc_az, rate_el, acc_el = out[0], out[1], out[2], out[3]
    valid_az, valid_el = out[4] > 0.5, out[5] > 0.5
    w_az, a_az = _fused_step(kf_az, rate_az, acc_az, valid_az)
    w_el, a_el = _fused_step(kf_el, rate_el, acc_el, valid_el)
    ls[0] += w_az * dt
    ls[1] += w_el * dt
    ls[2] += rate_az * dt
    ls[3] += rate_el * dt
    t_az = controller_step(p_az, s_az, w_az, a_az, valid_az, ref_az, out[9])
    t_el = controller_step(p_el, s_el, w_el, a_el, valid_el, ref_el, out[10])
    v_az = torque_to_volts(t_az, g_az)
    v_el = torque_to_volts(t_el, g_el)
    ls[9] = v_az
    ls[10] = v_el
    row[col[0]] = t
    row[col[1]] = status
    i = col[2]
    row[i] = w_az
    row[i + 1] = a_az
    row[i + 2] = w_el
    row[i + 3] = a_el
    row[i + 4] = t_az
    row[i + 5] = t_el
    row[i + 6] = v_az
    row[i + 7] = v_el
    row[i + 8] = ls[0]
    row[i + 9] = ls[1]
    row[i + 10] = ls[2]
    row[i + 11] = ls[3]
    row[i + 12] = s_az[int(p_az[12])]
    row[i + 13] = s_el[int(p_el[12])]


@njit(cache=True, error_model="numpy")
def rest_block(arrays, ep, es, noise, sub_noise, accel, gyro, enc, n):
    """``n`` ticks at rest (armed, outputs held at zero: the offset zeroing, 3.2.2): each the
    rig's advance and read, its sample's accelerometer volts, gyro rates and encoder counts into
    row k of ``accel``, ``gyro``, ``enc``, then the zero write."""
    accel_buf, gyro_buf, q = arrays[12], arrays[13], arrays[0]
    for k in range(n):
        _advance(arrays, ep, es, noise, sub_noise, k)
        es[3] = 0.0  # the read takes the clip flag
        for i in range(accel_buf.shape[0]):
            accel[k, i] = accel_buf[i]
        for i in range(3):
            gyro[k, i] = gyro_buf[i]
        enc[k, 0] = rad_to_counts(q[1], ep[6])
        enc[k, 1] = rad_to_counts(q[3], ep[7])
        _write(ep, es, 0.0, 0.0)


@njit(cache=True, error_model="numpy")
def run_block(arrays, ep, es, noise, sub_noise, sensing, scratch, kf_az, kf_el, ls, ctl, safety,
              col, rows, n):  # fmt: skip
    """Up to ``n`` ticks into ``rows``; returns (ticks done, code): code 0, or the safety code
    (:func:`hil.loop.safety.check_kernel`) or :data:`NAN_COMMAND` of the tick that stopped the
    block, whose row is ``rows[done]`` (computed, not written to the rig)."""
    lim, st, window, lay, abort = safety
    truth, out, tr = arrays[7], scratch[1], col[3]
    for k in range(n):
        _advance(arrays, ep, es, noise, sub_noise, k)
        row = rows[k]
        t = es[0] * ep[0]
        status = _sense_tick(arrays, ep, es, sensing, scratch, kf_az, kf_el, row)
        _control(ls, ctl, kf_az, kf_el, out, row, col, t, status)
        code = check_kernel(lim, st, window, lay, status, row, arrays[12], arrays[13], t, abort)
        if code:
            return k, code
        v_az, v_el = ls[9], ls[10]
        if v_az != v_az or v_el != v_el:
            return k, NAN_COMMAND
        _write(ep, es, v_az, v_el)
        row[tr] = truth[0]
        row[tr + 1] = truth[1]
        row[tr + 2] = truth[2]
        row[tr + 3] = truth[3]
    return n, 0


class TickBatches:
    """The Python side of :func:`run_block` for one run: the loop's, the controllers' and the
    safety monitor's state taken into arrays before a block and put back after, so that the
    tick path can take over at any tick (a fault window, the last tick) where a block left off.
    """

    def __init__(self, source, loop, safety, block_rows: int = 1000) -> None:
        self.source, self.loop, self.safety = source, loop, safety
        self.rows = np.zeros((block_rows, R.N_FIELDS))
        per = loop.per_tick
        m = loop.sensing
        self.scratch = (
            np.zeros(2, dtype=np.int64),
            m._out,
            m._scratch_row,
            np.zeros((per - 1, 6)),
            np.zeros(per - 1, dtype=np.int64),
        )
        self.ctl = (loop.ctl_az.p, loop.ctl_az.s, loop.ctl_el.p, loop.ctl_el.s)
        self.ls = np.zeros(11)
        self.modes = [0, 0]

    def _load(self) -> None:
        loop, ls = self.loop, self.ls
        ls[:] = (
            loop.err_az, loop.err_el, loop.gyro_int_az, loop.gyro_int_el, loop.dt,
            loop._gain_az, loop._gain_el, loop.rate_ref_az, loop.rate_ref_el, loop.volts_az,
            loop.volts_el,
        )  # fmt: skip

    def _store(self, ticks: int) -> None:
        loop, ls = self.loop, self.ls.tolist()
        loop.err_az, loop.err_el, loop.gyro_int_az, loop.gyro_int_el = ls[:4]
        loop.volts_az, loop.volts_el = ls[9], ls[10]
        for kf in (loop.kf_az, loop.kf_el):
            kf.rate, kf.accel = float(kf.x[6]), float(kf.x[7])
        self._switches(ticks)

    def _switches(self, ticks: int) -> None:
        """The controller mode switches in the block's rows, as the loop's events."""
        if not ticks:
            return
        loop, rows = self.loop, self.rows[:ticks]
        found = []
        for a, axis in enumerate(("az", "el")):
            modes = rows[:, R.FUSED0 + 12 + a]
            prev = np.concatenate(([self.modes[a]], modes[:-1]))
            found += [(int(k), a, axis, int(modes[k])) for k in np.flatnonzero(modes != prev)]
            self.modes[a] = int(modes[-1])
        for k, _a, axis, mode in sorted(found):  # in time order, az before el (the tick path's)
            loop.events.append((float(rows[k, R.T]), axis, loop.switch_text(mode)))

    def rest(self, zeroing, n: int) -> int:
        """Up to ``n`` ticks at rest into ``zeroing`` (:class:`hil.estimation.sensing.
        OffsetZeroing`); how many (0: the tick path must run the next one)."""
        src = self.source
        n = src.prepare(min(n, self.rows.shape[0]))
        if n <= 0:
            return 0
        accel, gyro, enc = zeroing.slots(n)
        rest_block(src.arrays, src.edge_params, src.edge_state, src.noise, src.sub_noise,
                   accel, gyro, enc, n)  # fmt: skip
        src.commit(n)
        zeroing.taken(n)
        return n

    def run(self, n: int) -> tuple[int, int]:
        """Up to ``n`` ticks (fewer before a fault window; 0: the tick path must run the next
        one). Returns (ticks done, code) as :func:`run_block`; with a code, ``rows[done]`` is
        the tick that stopped it (its physics and loop state advanced, its command unwritten).
        """
        src = self.source
        n = src.prepare(min(n, self.rows.shape[0]))
        if n <= 0:
            return 0, 0
        m, safety, loop = self.loop.sensing, self.safety, self.loop
        sensing = (
            m._bias_v, m._zero_v, m._inv_scale, m._limit, m._matrix, m._masks, m._gyro_index,
            m._gyro_offset, m._rpc, m._layout, m._saturation_bits,
        )  # fmt: skip
        lim, st, window, lay = safety.kernel_arrays()
        self.modes = [loop.ctl_az.mode, loop.ctl_el.mode]  # a tick between blocks may switch
        self._load()
        done, code = run_block(
            src.arrays, src.edge_params, src.edge_state, src.noise, src.sub_noise, sensing,
            self.scratch, loop.kf_az.x, loop.kf_el.x, self.ls, self.ctl,
            (lim, st, window, lay, safety.abort), _COLUMNS, self.rows, n,
        )  # fmt: skip
        advanced = done + (1 if code else 0)
        src.commit(advanced)
        safety.load_state(st)
        self._store(advanced)
        return done, code


drop_if_stale((run_block, rest_block, _advance, _write, _sense_tick, _control), DEPENDS)

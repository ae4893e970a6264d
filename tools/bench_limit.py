#!/usr/bin/env python3
"""Benchmark: the machine's limit for a virtual-time run - the same plant and loop kernels in
one bare numba loop, with no rows, log, scheduler or Python per tick.

Each tick: the plant kernel (``hil.plant.dynamics.tick``: the coupled gimbal's substeps, the
sensors' lags and delays, the sensor read), its noise, the encoders, the sensing kernel
(``hil.estimation.sensing._sense``: calibration, saturation, the array's angular acceleration,
rotation into the axes), the two Kalman filters (``hil.estimation.kalman._fused_step``) and the
standard PII2 (eq. 2.106, compiled here: the controllers are Python objects today), the torque
limited and quantized by the DAC. The arrays are the simulated rig's and the fused loop's own,
built from the rig file. What a run adds to this (the scheduler's Python per tick, the record
row, the log, the metric) is what the other benchmarks measure beside it:

    python tools/bench_limit.py [--rig profiles/rigs/simulated.toml] [--duration 20] [--repeat 5]

Prints the median microseconds per tick and the real-time factor on one pinned core.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from pathlib import Path

import numpy as np
from numba import njit

from drivers.simulated import SimulatedRig
from hil.estimation.kalman import _fused_step
from hil.estimation.sensing import _sense
from hil.loop.fused_loop import FusedLoop
from hil.kernel_cache import drop_if_stale
from hil.plant import dynamics as gd
from hil.config.rigfile import load_rig, samples_per_tick
from hil.profiles.loader import find_profile

ROOT = Path(__file__).resolve().parent.parent


@njit(cache=True, error_model="numpy")
def bare_loop(n, plant, sens_args, kf_az, kf_el, pii2, cmd_scale, counts, rng_seed):
    """``n`` ticks of plant, sensing, filters and PII2 on both axes; returns the last torques."""
    state, p, bodies, base, table, cmd, hist, truth, iv, scratch, sens, sp, noise, accel, gyro = (
        plant
    )
    bias, zero, inv_scale, limit, matrix, masks, gidx, goff, rpc, out, row, layout = sens_args
    kp_az, ki_az, kv_az, kp_el, ki_el, kv_el, dt, lim_az, lim_el = pii2
    gain_az, gain_el, lsb = cmd_scale
    cpr_az, cpr_el = counts
    np.random.seed(rng_seed)
    enc = np.zeros(2, dtype=np.int64)
    i1 = np.zeros(2)
    i2 = np.zeros(2)
    u_az = 0.0
    u_el = 0.0
    for _ in range(n):
        for k in range(noise.shape[0]):
            noise[k] = np.random.standard_normal()
        status = gd.tick(
            state, p, bodies, base, table, cmd, hist, truth, iv, scratch, sens, sp, noise,
            accel, gyro,
        )  # fmt: skip
        enc[0] = math.floor(state[gd.ST_Q] * cpr_az / (2 * math.pi))
        enc[1] = math.floor(state[gd.ST_Q + 2] * cpr_el / (2 * math.pi))
        status = _sense(
            accel, gyro, enc, status, bias, zero, inv_scale, limit, matrix, masks, gidx, goff,
            rpc, out, row, layout,
        )  # fmt: skip
        w_az, _a_az = _fused_step(kf_az, out[0], out[1], out[4] > 0.5)
        w_el, _a_el = _fused_step(kf_el, out[2], out[3], out[5] > 0.5)
        # PII2 on each axis (eq. 2.106), conditional integration at the limit
        for axis in range(2):
            e = -(w_az if axis == 0 else w_el)
            kp, ki, kv = (kp_az, ki_az, kv_az) if axis == 0 else (kp_el, ki_el, kv_el)
            lim = lim_az if axis == 0 else lim_el
            j1 = i1[axis] + e * dt
            j2 = i2[axis] + j1 * dt
            u = kp * e + ki * j1 + kv * j2
            if -lim <= u <= lim:
                i1[axis], i2[axis] = j1, j2
            u = min(lim, max(-lim, u))
            if axis == 0:
                u_az = u
            else:
                u_el = u
        # the DAC: volts quantized, back to torque (what the rig writes and the plant gets)
        v_az = math.floor(u_az / gain_az / lsb + 0.5) * lsb if lsb > 0 else u_az / gain_az
        v_el = math.floor(u_el / gain_el / lsb + 0.5) * lsb if lsb > 0 else u_el / gain_el
        cmd[0] = v_az * gain_az
        cmd[1] = v_el * gain_el
    return u_az, u_el


drop_if_stale(
    (bare_loop,), ("hil/plant/dynamics.py", "hil/estimation/sensing.py", "hil/estimation/kalman.py")
)  # numba would keep the bare loop's old plant after a change of the plant's file


def setup(spec, profile):
    """The rig's and the loop's own arrays for :func:`bare_loop`."""
    rig = SimulatedRig(spec, profile.base_arrays(), 1)
    loop = FusedLoop(spec, "standard")
    pl = rig.plant
    plant = (
        pl.state, pl.p, pl.params.bodies, pl.base_packed, pl.base_table, pl.cmd, pl.hist,
        pl.truth, pl.iv, pl.scratch, rig._sens, rig._sp, rig._noise, rig._accel_buf,
        rig._gyro_buf,
    )  # fmt: skip
    m = loop.sensing
    sens_args = (
        m._bias_v, m._zero_v, m._inv_scale, m._limit, m._matrix, m._masks, m._gyro_index,
        m._gyro_offset, m._rpc, m._out, m._scratch_row, m._layout,
    )  # fmt: skip
    std_az, std_el = spec.controllers.standard.az, spec.controllers.standard.el
    ax = spec.axes
    pii2 = (
        std_az.kp, std_az.ki, std_az.kv, std_el.kp, std_el.ki, std_el.kv, spec.loop.period_s,
        ax.az.output_limit_v * ax.az.drive_gain_nm_per_v,
        ax.el.output_limit_v * ax.el.drive_gain_nm_per_v,
    )  # fmt: skip
    dac_bits = spec.plant.dac_bits
    cmd_scale = (
        ax.az.drive_gain_nm_per_v,
        ax.el.drive_gain_nm_per_v,
        20.0 / 2**dac_bits if dac_bits else 0.0,
    )
    counts = (ax.az.encoder_counts_per_rev, ax.el.encoder_counts_per_rev)
    return plant, sens_args, loop.kf_az.x, loop.kf_el.x, pii2, cmd_scale, counts


def limit_in_child(repeat: int = 3) -> float:
    """This tool's median µs a tick, measured in a process of its own (it pins itself to one
    core), for the benchmarks that print their figures beside it."""
    import subprocess
    import sys

    res = subprocess.run(
        [sys.executable, __file__, "--repeat", str(repeat), "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    return float(json.loads(res.stdout.strip().splitlines()[-1])["limit_us_per_tick"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default=str(ROOT / "profiles/rigs/simulated.toml"))
    ap.add_argument("--profile", default="yaw-1hz")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per repeat")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    spec = load_rig(args.rig).spec
    if samples_per_tick(spec) > 1:
        raise SystemExit(
            f"bench_limit: {args.rig}: estimator.rate_hz above the loop's is not in the bare loop "
            "yet (one filter step a tick); use a rig with estimator.rate_hz = loop.rate_hz"
        )
    profile = find_profile(args.profile)
    n = int(round(args.duration * spec.loop.rate_hz))
    bare_loop(10, *setup(spec, profile), 1)  # compile (or load from numba's cache)
    walls = []
    for k in range(args.repeat):
        parts = setup(spec, profile)
        t0 = time.perf_counter()
        u = bare_loop(n, *parts, k + 1)
        walls.append(time.perf_counter() - t0)
        assert all(math.isfinite(x) for x in u), u  # a loop that went unstable is no limit
    wall = statistics.median(walls)
    out = {
        "rig": Path(args.rig).name,
        "loop_rate_hz": spec.loop.rate_hz,
        "substeps_per_tick": spec.plant.substeps_per_tick,
        "estimator_rate_hz": spec.estimator.rate_hz or spec.loop.rate_hz,
        "ticks": n,
        "repeats": args.repeat,
        "limit_us_per_tick": 1e6 * wall / n,
        "limit_realtime_factor": args.duration / wall,
    }
    if args.json:
        print(json.dumps(out))
        return
    print(
        f"the limit ({out['rig']}, {spec.loop.rate_hz:g} Hz loop, "
        f"{spec.plant.substeps_per_tick} plant substeps a tick): "
        f"{out['limit_us_per_tick']:.1f} us a tick, {out['limit_realtime_factor']:.0f}x real "
        f"time on one core (median of {args.repeat} x {args.duration:g} s)"
    )


if __name__ == "__main__":
    main()

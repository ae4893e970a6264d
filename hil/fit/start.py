"""Start values from the identification (3.1.1-3.3.4), read off the logs as ``hil identify``
reads them: from a sweep the inertia (the low-frequency gain), the structural mode (the
resonance peak) and the transport delays (the phase slope in the rigid band); from a friction
run the Coulomb friction (the legs' torque offset) and the stiction (the ramp's break-away)."""

from __future__ import annotations

import math

import numpy as np

from hil.config.rigfile import RigFile
from hil.estimation.kinematics import AccelerometerArray
from hil.fit.logs import FitLog
from hil.fit.replay import LogArrays
from hil.identify.procedures import (
    BREAKAWAY_RAD,
    RAMP_HOLD_S,
    coulomb_from_legs,
    stepped_response,
)
from hil.units import DEG

BODY = {"az": 2, "el": 1}  # the body axis (gyro, array) that is the gimbal axis at zero elevation
RIGID_HZ = 40.0  # under the first structural mode (3.3.4)


def responses(arrays: LogArrays, spec: RigFile) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frequencies, torque -> rate (rad/s per N m), torque -> array angular acceleration) of a
    logged sweep, one point per stepped frequency (the DFT over its measuring cycles)."""
    log = arrays.log
    dt = float(log.t[1] - log.t[0])
    segs = log.sweep_segments()
    b, i = BODY[log.axis], 0 if log.axis == "az" else 1
    rate = log.gyro_dps[:, b] * DEG
    scale = np.array([c.scale_v_per_mps2 for c in spec.accelerometers.channels])
    m = AccelerometerArray.from_spec(spec.accelerometers).matrix
    alpha = ((log.accel_v - log.accel_v[:100].mean(axis=0)) / scale) @ m[b]
    u = arrays.torque[:, i]
    f = np.array([sg[3] for sg in segs])
    return f, stepped_response(rate, u, segs, dt), stepped_response(alpha, u, segs, dt)


def sweep_starts(arrays: LogArrays, spec: RigFile, zeta: float) -> dict[str, float]:
    """The identification's figures for the sweep's axis (and both transport delays)."""
    f, hr, ha = responses(arrays, spec)
    axis = arrays.log.axis
    if len(f) < 3:  # a sweep stopped early: no figures from it
        return {}
    low = f <= 2.5 * f[0]
    inertia = float(np.mean(1.0 / np.abs(ha[low])))
    above = f > RIGID_HZ
    peak = float(f[above][np.argmax(np.abs(ha[above]))]) if above.any() else math.nan
    mode = peak / math.sqrt(1 - 2 * zeta * zeta) if 2 * zeta * zeta < 1 else peak
    pl, T = spec.plant, spec.loop.period_s
    assert pl is not None
    rigid = f <= RIGID_HZ
    w = 2 * np.pi * f[rigid]
    out = {f"{axis}.inertia": inertia, f"{axis}.mode_hz": mode}
    for name, h, bw in (("gyro_delay", hr[rigid] * 1j * w * inertia, pl.gyro_bandwidth_hz),
                        ("accel_delay", ha[rigid] * inertia, pl.accel_bandwidth_hz)):  # fmt: skip
        if rigid.sum() > 2:
            total = -np.polyfit(w, np.unwrap(np.angle(h)), 1)[0]
            lag = T / 2 + pl.drive_time_constant_s + (1 / (2 * math.pi * bw) if bw else 0.0)
            out[name] = float(total - lag)
    return out


def ramp_ticks(log: FitLog) -> int:
    """The ticks of a friction log's break-away ramp (0: a log without one)."""
    s = log.settings
    if "ramp_s" not in s:
        return 0
    return int(
        round((s["ramp_s"] + s.get("ramp_hold_s", RAMP_HOLD_S)) / float(log.t[1] - log.t[0]))
    )


def breakaway_tick(arrays: LogArrays) -> int | None:
    """The first tick of a friction log's ramp at which its bearing has moved
    :data:`~hil.identify.procedures.BREAKAWAY_RAD` (None: it never broke away)."""
    i = 0 if arrays.log.axis == "az" else 1
    n = ramp_ticks(arrays.log)
    moved = np.abs(arrays.enc[:n, i] - arrays.enc[0, i]) > BREAKAWAY_RAD
    return int(np.argmax(moved)) if moved.any() else None


def friction_starts(arrays: LogArrays) -> dict[str, float]:
    """The friction run's Coulomb friction as ``hil identify friction`` computes it (half the
    legs' torque offset at the same angles) and its break-away torque (the stiction)."""
    log = arrays.log
    i = 0 if log.axis == "az" else 1
    ramp = ramp_ticks(log)
    legs = log.settings.get("legs")
    n1 = int(legs[0][1]) if legs else (len(log.t) - ramp) // 2
    skip = int(round(1.0 / float(log.t[1] - log.t[0])))
    out = {}
    try:
        out[f"{log.axis}.coulomb"] = coulomb_from_legs(
            arrays.torque[:, i], arrays.enc[:, i], ramp, ramp + n1, skip, ramp + 2 * n1
        )[0]
    except (RuntimeError, ValueError):
        pass
    k = breakaway_tick(arrays)
    if k is not None:
        out[f"{log.axis}.stiction"] = float(abs(arrays.torque[k, i]))
    return out


def identified_starts(
    logs: list[FitLog], spec: RigFile, values: dict[str, float]
) -> dict[str, float]:
    """The rig file's values with the sweeps' figures where they are plausible (within a factor
    of two of the rig file's; the delays averaged over the sweeps)."""
    out = dict(values)
    delays: dict[str, list[float]] = {"gyro_delay": [], "accel_delay": []}
    for log in logs:
        if log.procedure == "friction":
            for name, v in friction_starts(LogArrays.of(log, spec)).items():
                if math.isfinite(v) and 0.5 < v / max(values[name], 1e-9) < 2.0:
                    out[name] = v
            continue
        if log.procedure != "sweep":
            continue
        got = sweep_starts(LogArrays.of(log, spec), spec, values[f"{log.axis}.mode_damping"])
        for name, v in got.items():
            if name in delays:
                delays[name].append(v)
            elif math.isfinite(v) and 0.5 < v / values[name] < 2.0:
                out[name] = v
    for axis in ("az", "el"):  # the rig file's rule, stiction >= Coulomb
        out[f"{axis}.stiction"] = max(out[f"{axis}.stiction"], out[f"{axis}.coulomb"])
    for name, vs in delays.items():
        if vs and 0.0 < float(np.mean(vs)) < 2 * values[name] + 1e-3:
            out[name] = float(np.mean(vs))
    return out

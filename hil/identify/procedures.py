"""Identification procedures on any rig (thesis 3.1, 3.2.1), through the rig interface.

Noise: 20 s at rest, outputs at zero. Sweep: stepped-sine torque command, Bode of command ->
array angular acceleration, inertia from the low-frequency gain. Friction: constant rate both
ways under the standard controller. The loops run under the scheduler like any test, with
the safety monitor on the rig file's ``[safety]`` limits as loosened by its
``[safety.identification]`` table.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy import signal

from hil import portable_math as pm
from hil.record import layout as R
from hil.loop.fused_loop import FusedLoop
from hil.identify.noise import NoiseStats, analyze_signal, plot_noise
from hil.identify.procedure_log import (
    finish_procedure_log,
    open_procedure_log,
    procedure_metadata,
)
from hil.profiles.loader import at_rest
from hil.rig.factory import build_rig
from hil.config.rigfile import LoadedRig, RigFile
from hil.rig import stop as hil_stop
from hil.loop.safety import SafetyMonitor
from hil.loop.scheduler import LoopFault, SafetyStop, Scheduler, acquire_at_rest
from hil.estimation.sensing import InertialSensing, OffsetZeroing
from hil.units import DEG


def identify_noise(
    rig_file: LoadedRig,
    duration_s: float,
    seed: int,
    out_dir: Path | None,
    progress: Callable[[float], None] | None = None,
    log: Path | None = None,
) -> list[NoiseStats]:
    """Record the rig at rest and analyze the gyro rates and the array angular accelerations;
    ``log``: an MCAP log of the samples (outputs at zero), for ``hil fit``."""
    spec = rig_file.spec
    fs = spec.loop.rate_hz
    n = int(round(duration_s * fs))
    rig = build_rig(rig_file, at_rest(), seed)
    sensing = InertialSensing(spec)
    gyro = np.zeros((n, 3))
    alpha = np.zeros((n, 3))
    i = 0
    stream = None
    if log is not None:
        meta = procedure_metadata(rig_file, "noise", "az", seed, n, {"duration_s": duration_s})
        try:
            mcap = open_procedure_log(log, meta, rig.ground_truth is not None)
        except BaseException:
            rig.close()
            raise
        stream = R.RecordStream([mcap])
    row = np.full(R.N_FIELDS, np.nan)

    def sink(sample) -> None:
        nonlocal i
        sensing.update(sample)
        gyro[i] = sample.gyro_dps
        alpha[i] = sensing.alpha
        if stream is not None:
            _rest_row(row, sample, rig.ground_truth)
            stream.push(row)
        i += 1
        if progress is not None and i % 500 == 0:
            progress(i / n)

    hil_stop.check("before the rig was armed")
    fault = ""
    try:
        rig.arm()
        acquire_at_rest(rig, n, sink)
    except BaseException as exc:  # noqa: BLE001 - outputs were at zero; say why in one line
        rig.safe()
        fault = str(exc) if isinstance(exc, SafetyStop) else f"{type(exc).__name__}: {exc}"
        raise LoopFault(fault, i) from exc
    finally:
        rig.safe()
        rig.close()
        if stream is not None:
            try:
                finish_procedure_log(mcap, i, None, fault)
            finally:
                stream.close()
    alpha_deg = alpha / DEG
    est = spec.estimator
    results = []
    for k, axis in enumerate("xyz"):
        results.append(analyze_signal(f"gyro_{axis}", "deg/s", gyro[:, k], fs, est.r_rate_dps2))
    for k, axis in enumerate("xyz"):
        results.append(
            analyze_signal(f"alpha_{axis}", "deg/s^2", alpha_deg[:, k], fs, est.r_accel_dps2)
        )
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        series = {f"gyro_{a}": gyro[:, k] for k, a in enumerate("xyz")}
        series.update({f"alpha_{a}": alpha_deg[:, k] for k, a in enumerate("xyz")})
        for r in results:
            plot_noise(out_dir / f"noise_{r.name}.png", r.name, r.unit, series[r.name], fs)
    return results


def _rest_row(row: np.ndarray, sample, truth) -> None:
    """A log row of one sample at rest: the raw signals, the zero commands, the truth."""
    row[R.T] = sample.t
    row[R.ACCEL_V : R.ACCEL_V + 12] = sample.accel_v
    row[R.GYRO_DPS : R.GYRO_DPS + 3] = sample.gyro_dps
    row[R.ENCODER : R.ENCODER + 2] = sample.encoder_counts
    for name in ("az_torque", "el_torque", "az_command_v", "el_command_v"):
        row[R.INDEX[name]] = 0.0
    if truth is not None:
        row[R.TRUTH0 : R.TRUTH0 + 2] = truth.angle
        row[R.TRUTH0 + 2 : R.TRUTH0 + 4] = truth.rate
    row[R.STATUS] = sample.status


class AngleHold:
    """A slow PID on one axis's encoder angle that keeps an open-loop procedure near where it
    started: without it the unbalanced elevation (its COG above the axis, Fig 3.5: an inverted
    pendulum of m g d = 0.13 N m/rad) falls under gravity and a sweep drifts past the
    mechanical limits (measured here: 60 deg within 4 s). Its bandwidth (``hz``, default
    1 Hz: a stiffness J w^2 = 0.46 N m/rad on the elevation) is a fifth of the sweep's lowest
    frequency, and the
    identification divides by the total command actually written, so it does not bias the
    Bode plot; it only keeps the rig inside its safety limits."""

    def __init__(self, inertia: float, dt: float, hz: float = 1.0) -> None:
        w = 2 * math.pi * hz
        self.kp, self.kd, self.ki = inertia * w * w, 2 * 0.7 * inertia * w, inertia * w * w * w / 4
        self.dt = dt
        self.prev = math.nan
        self.integral = 0.0

    def torque(self, angle: float) -> float:
        rate = 0.0 if self.prev != self.prev else (angle - self.prev) / self.dt
        self.prev = angle
        self.integral += angle * self.dt
        return -(self.kp * angle + self.kd * rate + self.ki * self.integral)


SWEEP_SETTLE_S, SWEEP_MEASURE_S = 0.1, 0.25


def sweep_frequencies(f_lo: float, f_hi: float, points: int) -> np.ndarray:
    return np.logspace(math.log10(f_lo), math.log10(f_hi), points)


def sweep_segments(
    freqs_hz: np.ndarray,
    dt: float,
    settle_s: float = SWEEP_SETTLE_S,
    measure_s: float = SWEEP_MEASURE_S,
) -> list[tuple[int, int, int, float]]:
    """Per frequency (start, measuring from, end) ticks and the frequency: whole cycles for
    settling and for measuring."""
    segments = []
    k0 = 0
    for f in freqs_hz:
        n_settle = int(math.ceil(max(settle_s, 3.0 / f) * f) / f / dt)
        n_meas = int(round(math.ceil(max(measure_s, 10.0 / f) * f) / f / dt))
        segments.append((k0, k0 + n_settle, k0 + n_settle + n_meas, float(f)))
        k0 += n_settle + n_meas
    return segments  # fmt: skip


def stepped_response(
    y: np.ndarray, u: np.ndarray, segments: list[tuple[int, int, int, float]], dt: float
) -> np.ndarray:
    """The response y/u of a stepped sine at each segment's frequency: the ratio of their DFTs
    over the segment's measuring cycles (3.1.1)."""
    H = np.empty(len(segments), dtype=complex)
    for i, (_, m0, m1, f) in enumerate(segments):
        t = np.arange(m0, m1) * dt
        ref = np.exp(-2j * np.pi * f * t)
        H[i] = np.sum(y[m0:m1] * ref) / np.sum(u[m0:m1] * ref)
    return H


class SweepLoop(FusedLoop):
    """Stepped-sine torque command on one axis (3.1.1), on top of a slow angle hold on both
    axes (:class:`AngleHold`); ``command`` is the total command written to the swept axis.

    The fused loop still runs (sensing, filters, record); only the command is replaced.
    """

    def __init__(
        self,
        spec,
        axis: str,
        freqs_hz: np.ndarray,
        amplitude_v: float,
        settle_s: float,
        measure_s: float,
    ) -> None:
        super().__init__(spec)
        self.axis = axis
        self.freqs = freqs_hz
        self.amplitude = amplitude_v
        dt = self.dt
        self.segments = sweep_segments(freqs_hz, dt, settle_s, measure_s)
        k0 = self.segments[-1][2]
        self.n_ticks = k0
        ax = spec.axes
        self._gain = {"az": ax.az.drive_gain_nm_per_v, "el": ax.el.drive_gain_nm_per_v}
        self._limit = {"az": ax.az.output_limit_v, "el": ax.el.output_limit_v}
        self.hold = {
            a: AngleHold(getattr(ax, a).inertia_kgm2, dt, min(1.0, freqs_hz[0] / 5))
            for a in ("az", "el")
        }
        self._k = 0
        self._seg = 0
        self.command = np.zeros(k0)

    def step(self, s, row) -> None:
        super().step(s, row)
        k = self._k
        while self._seg < len(self.segments) - 1 and k >= self.segments[self._seg][2]:
            self._seg += 1
        start, _, _, f = self.segments[self._seg]
        sweep = self.amplitude * pm.cos(2 * math.pi * f * (k - start) * self.dt)
        volts = {}
        for a, angle in (("az", self.sensing.angle_az), ("el", self.sensing.angle_el)):
            v = self.hold[a].torque(angle) / self._gain[a] + (sweep if a == self.axis else 0.0)
            lim = self._limit[a]
            volts[a] = min(lim, max(-lim, v))
        if k < self.n_ticks:
            self.command[k] = volts[self.axis]
        self._k = k + 1
        self.volts_az, self.volts_el = volts["az"], volts["el"]
        # the commands actually written, and the torques they ask for (the safety monitor's
        # torque-at-limit check reads the torque)
        i = R.FUSED0
        row[i + 6], row[i + 7] = volts["az"], volts["el"]
        row[i + 4], row[i + 5] = volts["az"] * self._gain["az"], volts["el"] * self._gain["el"]


class AccelCapture:
    """Record-stream consumer keeping the array's acceleration about one axis (deg/s^2)."""

    def __init__(self, axis: str, n: int) -> None:
        self._col = R.INDEX[f"{axis}_accel_measured"]
        self.values = np.zeros(n)
        self.count = 0

    def consume(self, block: np.ndarray) -> None:
        m = min(len(block), len(self.values) - self.count)
        self.values[self.count : self.count + m] = block[:m, self._col] / DEG
        self.count += m

    def close(self) -> None:
        pass


class TickProgress:
    """Record-stream consumer that reports the fraction of the procedure's ticks done (per
    block the stream hands over, never per tick)."""

    def __init__(self, n_ticks: int, report: Callable[[float], None]) -> None:
        self.n = max(1, n_ticks)
        self.count = 0
        self.report = report

    def consume(self, block: np.ndarray) -> None:
        self.count += len(block)
        self.report(min(1.0, self.count / self.n))

    def close(self) -> None:
        pass


def _run_procedure(
    rig_file: LoadedRig,
    loop,
    n_ticks: int,
    seed: int,
    consumers: list,
    progress: Callable[[float], None] | None = None,
    log: tuple[Path, dict] | None = None,
) -> None:
    """The procedure's loop under the scheduler; ``log``: (MCAP path, its ``run`` metadata)."""
    spec = rig_file.spec
    if progress is not None:
        consumers = [*consumers, TickProgress(n_ticks, progress)]
    zero_ticks = int(round(spec.zeroing.duration_s * spec.loop.rate_hz))
    rig = build_rig(rig_file, at_rest(), seed)
    mcap = None
    try:
        if log is not None:
            mcap = open_procedure_log(log[0], log[1], rig.ground_truth is not None)
    except BaseException:
        rig.close()
        raise
    stream = R.RecordStream(consumers + ([mcap] if mcap else []), timing=[mcap] if mcap else [])
    zeroing = OffsetZeroing(spec, zero_ticks) if zero_ticks else None
    safety = SafetyMonitor(spec, limits=spec.safety.for_identification())
    scheduler = Scheduler(rig, loop, stream, n_ticks, safety, zeroing)
    fault = ""
    try:
        scheduler.run()
    except LoopFault as exc:
        fault = exc.reason
        raise
    finally:
        try:
            if mcap is not None:
                finish_procedure_log(mcap, scheduler.ticks_done, _zeroing_record(loop), fault)
        finally:
            stream.close()
            rig.close()


def _zeroing_record(loop) -> dict[str, str]:
    s = loop.sensing
    return {
        "accel_offset_v": json.dumps(s.accel_offset_v.tolist()),
        "gyro_offset_dps": json.dumps(s.gyro_offset_dps),
    }


def identify_sweep(
    rig_file: LoadedRig,
    axis: str,
    seed: int = 1,
    f_lo: float = 5.0,
    f_hi: float = 200.0,
    points: int = 120,
    amplitude_v: float = 2.0,
    plot: Path | None = None,
    progress: Callable[[float], None] | None = None,
    log: Path | None = None,
) -> dict:
    """Bode of torque command -> array angular acceleration (3.1.1); inertia from its
    low-frequency gain (3.1.2.3): J = drive gain * 57.296 / gain (deg/s^2 per command unit).
    ``log``: an MCAP log of the procedure (for ``hil fit``)."""
    spec = rig_file.spec
    freqs = sweep_frequencies(f_lo, f_hi, points)
    loop = SweepLoop(spec, axis, freqs, amplitude_v, SWEEP_SETTLE_S, SWEEP_MEASURE_S)
    capture = AccelCapture(axis, loop.n_ticks)
    settings = {"f_lo_hz": f_lo, "f_hi_hz": f_hi, "points": points, "amplitude_v": amplitude_v}
    meta = procedure_metadata(rig_file, "sweep", axis, seed, loop.n_ticks, settings)
    _run_procedure(
        rig_file, loop, loop.n_ticks, seed, [capture], progress, (log, meta) if log else None
    )
    H = stepped_response(capture.values, loop.command, loop.segments, loop.dt)
    mag_db = 20 * np.log10(np.abs(H))
    low = freqs <= 2.5 * f_lo
    lf_db = float(np.mean(mag_db[low]))
    lf_gain = 10 ** (lf_db / 20)
    gain_nm_per_v = getattr(spec.axes, axis).drive_gain_nm_per_v
    peaks, _ = signal.find_peaks(mag_db, prominence=0.5)
    notches, _ = signal.find_peaks(-mag_db, prominence=0.5)
    phase = np.unwrap(np.angle(H))
    # the "monotonically increasing phase loss" of Fig. 3.2 is a delay: the slope of phase over
    # frequency in the rigid band (below 40 Hz, under the first structural mode), 3.3.4
    rigid = freqs <= 40.0
    delay_s = (
        float(-np.polyfit(2 * np.pi * freqs[rigid], phase[rigid], 1)[0])
        if rigid.sum() > 2
        else float("nan")
    )
    result = {
        "axis": axis,
        "low_freq_gain_db": lf_db,
        "low_freq_gain": lf_gain,
        "inertia_kgm2": gain_nm_per_v / (lf_gain * DEG),
        "peaks_hz": [float(freqs[i]) for i in peaks],
        "notches_hz": [float(freqs[i]) for i in notches],
        "delay_ms": delay_s * 1e3,
        "freq_hz": freqs.tolist(),
        "mag_db": mag_db.tolist(),
        "phase_deg": np.degrees(phase).tolist(),
        "units": "command units (V, +-10 full torque) -> deg/s^2",
    }
    if plot is not None:
        _plot_sweep(plot, result)
        result["plot"] = str(plot)
    return result


def _plot_sweep(path: Path, r: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax[0].semilogx(r["freq_hz"], r["mag_db"])
    ax[0].axhline(r["low_freq_gain_db"], color="grey", lw=0.5)
    ax[0].set_ylabel("magnitude, dB (deg/s^2 per command unit)")
    ax[0].set_title(f"{r['axis']}: torque command -> array angular acceleration (cf. Figs 3.2-3.3)")
    ax[1].semilogx(r["freq_hz"], r["phase_deg"])
    ax[1].set_ylabel("phase, deg")
    ax[1].set_xlabel("frequency, Hz")
    for a in ax:
        a.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


class TorqueCapture:
    """Record-stream consumer keeping one axis's commanded torque (N m) and encoder angle."""

    def __init__(self, axis: str, n: int) -> None:
        self._col = R.INDEX[f"{axis}_torque"]
        self._angle = R.INDEX[f"{axis}_angle_encoder"]
        self.values = np.zeros(n)
        self.angles = np.zeros(n)
        self.count = 0

    def consume(self, block: np.ndarray) -> None:
        m = min(len(block), len(self.values) - self.count)
        self.values[self.count : self.count + m] = block[:m, self._col]
        self.angles[self.count : self.count + m] = block[:m, self._angle]
        self.count += m

    def close(self) -> None:
        pass


class ConstantRateLoop(FusedLoop):
    """A break-away ramp, then constant-rate legs both ways, under slow angle loops of the
    procedure's own, not the rig file's controllers (a design tuned on a wrong plant may
    oscillate: measured, the shipped standard controller on a plant 30 % off ran its friction run
    as a limit cycle at the output limit).

    The ramp (the first ``ramp_ticks``): the tested axis's torque rises open loop by
    ``ramp_nm_per_tick`` from rest until the bearing breaks away (its encoder angle moves
    :data:`BREAKAWAY_RAD`): the torque then is the stiction (3.1.3's break-away). The legs: an
    :class:`AngleHold` at :data:`LEG_HOLD_HZ` tracks an angle moving at each leg's rate in turn
    (+rate, -rate, then +3 rate, -3 rate: two rates tell a viscous from a Coulomb friction). The
    other axis is held where it is by a 1 Hz :class:`AngleHold`."""

    def __init__(
        self,
        spec: RigFile,
        axis: str,
        legs: list[tuple[float, int]],
        ramp_ticks: int = 0,
        ramp_nm_per_tick: float = 0.0,
    ) -> None:
        """``legs``: (rate rad/s, ticks) of each leg, after the ramp."""
        super().__init__(spec)
        self.axis = axis
        self.legs = legs
        self.ramp_ticks = ramp_ticks
        self.ramp_step = ramp_nm_per_tick
        self.half = ramp_ticks + legs[0][1]
        self._k = 0
        self._angle0 = math.nan
        self._leg0: tuple[int, float] | None = None  # (tick, angle) where the legs start
        self.breakaway_nm = math.nan
        ax = spec.axes
        self._gain = {"az": ax.az.drive_gain_nm_per_v, "el": ax.el.drive_gain_nm_per_v}
        self._limit = {"az": ax.az.output_limit_v, "el": ax.el.output_limit_v}
        self.hold = {
            a: AngleHold(getattr(ax, a).inertia_kgm2, self.dt, LEG_HOLD_HZ if a == axis else 1.0)
            for a in ("az", "el")
        }

    def _tested_torque(self, k: int, angle: float) -> float:
        if self._angle0 != self._angle0:
            self._angle0 = angle
        if self._leg0 is None:
            if k < self.ramp_ticks:
                torque = self.ramp_step * k
                if abs(angle - self._angle0) > BREAKAWAY_RAD:
                    self.breakaway_nm = torque
                    self._leg0 = (k + 1, angle)
                return torque
            self._leg0 = (k, angle)
        k0, ref = self._leg0
        start = self.ramp_ticks
        for rate, n in self.legs:  # the reference angle: the legs' rates integrated
            ref += rate * (min(k, start + n) - max(k0, start)) * self.dt if k > start else 0.0
            start += n
            if k < start:
                break
        return self.hold[self.axis].torque(angle - ref)

    def step(self, s, row) -> None:
        super().step(s, row)  # sensing, filters, the record; the commands are replaced
        k = self._k
        self._k = k + 1
        sense = self.sensing
        i = R.FUSED0
        for j, a in enumerate(("az", "el")):
            angle = sense.angle_az if a == "az" else sense.angle_el
            torque = self._tested_torque(k, angle) if a == self.axis else self.hold[a].torque(angle)
            lim = self._limit[a]
            volts = min(lim, max(-lim, torque / self._gain[a]))
            row[i + 6 + j], row[i + 4 + j] = volts, volts * self._gain[a]
            if a == "az":
                self.volts_az = volts
            else:
                self.volts_el = volts


def friction_legs(rate_dps: float, span_deg: float, fs: float) -> list[tuple[float, int]]:
    """(rate deg/s, ticks) of the friction run's legs: the span both ways at the rate, then at
    three times the rate."""
    n1 = int(round(span_deg / rate_dps * fs))
    n3 = int(round(span_deg / (3 * rate_dps) * fs))
    return [(rate_dps, n1), (-rate_dps, n1), (3 * rate_dps, n3), (-3 * rate_dps, n3)]


LEG_HOLD_HZ = 3.0  # the legs' angle loop: ~50x under the modes, ~2 % of a cycle in delays
BREAKAWAY_RAD = 50e-6
RAMP_S, RAMP_HOLD_S = 2.0, 1.0  # the break-away ramp to twice the rig file's stiction, then hold


def coulomb_from_legs(
    torque: np.ndarray, angle: np.ndarray, start: int, half: int, skip: int, end: int
) -> tuple[float, float, float, float]:
    """(Coulomb friction, mean forward and backward torque, the common span in rad) from the
    constant-rate legs ``start..half`` and ``half..end``: half the offset between the
    torque-versus-angle traces over the angles both legs cover (3.1.3)."""
    fwd_t, fwd_a = torque[start + skip : half], angle[start + skip : half]
    bwd_t, bwd_a = torque[half + skip : end][::-1], angle[half + skip : end][::-1]
    lo, hi = max(fwd_a.min(), bwd_a.min()), min(fwd_a.max(), bwd_a.max())
    if hi <= lo:
        raise RuntimeError("friction identification: the two legs share no angle range")
    grid = np.linspace(lo, hi, 200)
    order_f, order_b = np.argsort(fwd_a), np.argsort(bwd_a)
    t_fwd = np.interp(grid, fwd_a[order_f], fwd_t[order_f])
    t_bwd = np.interp(grid, bwd_a[order_b], bwd_t[order_b])
    friction = 0.5 * float(np.mean(t_fwd - t_bwd))
    return friction, float(np.mean(t_fwd)), float(np.mean(t_bwd)), float(hi - lo)


def identify_friction(
    rig_file: LoadedRig,
    axis: str,
    seed: int = 1,
    rate_dps: float = 2.0,
    span_deg: float = 10.0,
    transient_s: float = 1.0,
    progress: Callable[[float], None] | None = None,
    log: Path | None = None,
) -> dict:
    """Coulomb friction from constant-rate motion both ways (3.1.3): half the offset between the
    torque-versus-angle traces, compared at the same angles over the span both legs cover, so
    that position-dependent torques (unbalance, Fig 3.5; cogging, Fig 3.4) cancel. Before the
    legs, a torque ramp from rest gives the break-away torque (``breakaway_nm``, the stiction)."""
    spec = rig_file.spec
    fs = spec.loop.rate_hz
    ramp = int(round((RAMP_S + RAMP_HOLD_S) * fs))
    legs = friction_legs(rate_dps, span_deg, fs)
    n = ramp + sum(t for _, t in legs)
    ramp_step = 2 * getattr(spec.axes, axis).stiction_nm / (RAMP_S * fs)
    loop = ConstantRateLoop(spec, axis, [(r * DEG, t) for r, t in legs], ramp, ramp_step)
    cap = TorqueCapture(axis, n)
    settings = {
        "rate_dps": rate_dps,
        "span_deg": span_deg,
        "ramp_s": RAMP_S,
        "ramp_hold_s": RAMP_HOLD_S,
        "legs": legs,
    }
    meta = procedure_metadata(rig_file, "friction", axis, seed, n, settings)
    _run_procedure(rig_file, loop, n, seed, [cap], progress, (log, meta) if log else None)
    skip = int(transient_s * fs)
    end = ramp + 2 * legs[0][1]
    friction, t_fwd, t_bwd, span = coulomb_from_legs(
        cap.values, cap.angles, ramp, loop.half, skip, end
    )
    return {
        "axis": axis,
        "friction_nm": friction,
        "breakaway_nm": loop.breakaway_nm,
        "torque_forward_nm": t_fwd,
        "torque_backward_nm": t_bwd,
        "rate_dps": rate_dps,
        "span_deg": span_deg,
        "common_span_deg": span / DEG,
    }

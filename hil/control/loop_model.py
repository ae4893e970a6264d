"""The discrete control loop of one axis as a python-control model: margins, stability, stiffness.

Everything in the loop is in the model, at the 1 kHz sample time:

* plant: motor torque (after the drive's first-order lag) -> inertial rate of the sensor body,
  the decoupled two-body model of each axis with its compliance (3.3.6), discretized with the
  zero-order hold of the DAC (``c2d``, exact);
* sensors: the gyro's and the accelerometers' bandwidths, and their transport delays sampled
  exactly (the modified z-transform: any fraction of a sample, no Pade term);
* the steady-state Kalman filter (3.2.3) as a discrete state-space system from [gyro rate,
  array acceleration] to [rate, acceleration] estimates;
* the controller as discrete transfer functions from the two estimates to torque,
  u = -(C_w w^ + C_a a^), exactly as :mod:`hil.control.laws` computes it.

The open loop is broken at the torque command, L = C_w S_w + C_a S_a; python-control gives its
margins and the closed loop's poles (stable iff all inside the unit circle). The dynamic
stiffness D/theta (2.108, 2.121) is (1 + L) / P_theta, P_theta the torque -> angle plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from hil.plant import dynamics as gd
from hil.config.controllers import configured
from hil.config.rigfile import samples_per_tick, torque_limit
from hil.control.kind import controller_kind
from hil.estimation.filter_analysis import steady_state
from hil.docstrings import filled
from hil.thesis import FREQUENCIES_HZ, THESIS_MARGINS

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


_NAME = (
    "name : str\n    A registered controller's name (:data:`hil.config.controllers.CONTROLLERS`)."
)
_AXIS = "axis : {'az', 'el'}\n    The axis."
_SPEC = "spec : RigFile\n    The validated rig file (plant, axes, estimator, loop rate, controller tables)."
_GAINS = (
    "gains : dict, optional\n    Standard-controller gains (kp, ki, kv) instead of the rig file's."
)
_PARAMETERS = {  # the numpydoc entries of the parameters this module's functions share
    "spec": _SPEC,
    "plant": f"{_AXIS}\n{_SPEC}",
    "controller": f"{_NAME}\n{_AXIS}\n{_SPEC}",
    "controller_gains": f"{_NAME}\n{_AXIS}\n{_SPEC}\n{_GAINS}",
    "gains": _GAINS,
    "dt": "dt : float, optional\n    The sample time, s (default the loop's; the filter's when faster).",
}


def _plant_s(axis: str, spec: RigFile) -> control.TransferFunction:
    """Continuous torque -> sensor-body rate of the decoupled axis model (drive lag included)."""
    s = control.tf("s")
    pl = spec.plant
    if pl is None:  # a bench rig: the identified rigid inertia
        P = 1 / (getattr(spec.axes, axis).inertia_kgm2 * s)
        return P
    from hil.plant.model import PlantParameters

    p = PlantParameters(spec).p
    if axis == "az":
        jm, jl, k, c = p[gd.P_J_AZ_M], p[gd.P_J_AZ_L], p[gd.P_K1], p[gd.P_C1]
        P = (
            1 / ((jm + jl) * s)
            if k == 0
            else (c * s + k) / (s * (jm * jl * s * s + (jm + jl) * (c * s + k)))
        )
    else:
        jm, ja, k, c = p[gd.P_J_EL_M], p[gd.P_J_EL_A], p[gd.P_K3], p[gd.P_C3]
        P = (
            1 / ((jm + ja) * s)
            if k == 0
            else (ja * s * s + c * s + k) / (s * (jm * ja * s * s + (jm + ja) * (c * s + k)))
        )
    tau = pl.drive_time_constant_s
    return P / (tau * s + 1) if tau > 0 else P


def _power(zinv, n: int, dt: float):
    sys = control.ss([], [], [], [[1.0]], dt)
    for _ in range(n):
        sys = control.series(sys, zinv)
    return sys


def _sampled(cont: control.StateSpace, delays: tuple[float, ...], dt: float) -> control.StateSpace:
    """The outputs of a continuous single-input system driven through a zero-order hold, each
    sampled its own delay late: exact for any delay (the modified z-transform), no Pade term.

    With delay = q dt + r (0 <= r < dt) the reading at tick k is the output at
    (k - 1 - q) dt + tau, tau = dt - r: y_k = C e^(A tau) x_(k-1-q) + (C Gamma(tau) + D) u_(k-1-q),
    Gamma(tau) = int_0^tau e^(A s) ds B. The outputs share the states (a minimal realization:
    one copy of the plant), then each is delayed by its q + 1 whole ticks.
    """
    from scipy.linalg import expm

    A, B = np.asarray(cont.A), np.asarray(cont.B)
    C, D = np.asarray(cont.C), np.asarray(cont.D)
    n = A.shape[0]

    def phi_gamma(t: float) -> tuple[np.ndarray, np.ndarray]:
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n:] = A * t, B * t
        E = expm(M)
        return E[:n, :n], E[:n, n:]

    Phi, Gam = phi_gamma(dt)
    rows_c, rows_d, lines = [], [], []
    zinv = control.ss(control.tf([1.0], [1.0, 0.0], dt))
    for i, d in enumerate(delays):
        q = int(math.floor(d / dt + 1e-9))
        r = d - q * dt
        Pt, Gt = phi_gamma(dt - (r if r > 1e-12 else 0.0))
        rows_c.append(C[i : i + 1] @ Pt)
        rows_d.append(C[i : i + 1] @ Gt + D[i : i + 1])
        lines.append(_power(zinv, q + 1, dt))
    read = control.ss(Phi, Gam, np.vstack(rows_c), np.vstack(rows_d), dt)
    return control.series(read, control.append(*lines))


@filled(_PARAMETERS)
def sensor_paths(
    axis: str, spec: RigFile, dt: float | None = None
) -> tuple[control.StateSpace, control.TransferFunction]:
    """Discrete torque -> [gyro rate, array acceleration], and the continuous torque -> rate plant.

    The drive lag, the plant and the sensors' first-order lags are continuous; the command is
    held over the tick and each sensor is read its transport delay late, exactly
    (:func:`_sampled`), as the software plant reads its history.

    Parameters
    ----------
    %(plant)s
    %(dt)s

    Returns
    -------
    meas : control.StateSpace
        Torque command (N m) to [gyro rate (rad/s), array acceleration (rad/s^2)] at the loop's
        sample time: zero-order hold, sensor lags and transport delays included (one realization).
    plant : control.TransferFunction
        The continuous torque -> sensor-body rate plant (3.3.6).
    """
    dt = dt or spec.loop.period_s
    P = _plant_s(axis, spec)
    pl = spec.plant
    gyro_delay = pl.gyro_delay_s if pl else 0.0015
    accel_delay = pl.accel_delay_s if pl else 0.0015
    bw = pl.gyro_bandwidth_hz if pl else 0.0
    bwa = pl.accel_bandwidth_hz if pl else 0.0
    Pss = control.ss(P)
    # the same states give the rate (C x) and its derivative, the acceleration (C A x + C B u)
    both = control.ss(
        Pss.A, Pss.B, np.vstack([Pss.C, Pss.C @ Pss.A]), np.vstack([Pss.D, Pss.C @ Pss.B])
    )
    one = control.tf([1.0], [1.0])
    g_filter = control.tf([1.0], [1 / (2 * math.pi * bw), 1.0]) if bw else one
    a_filter = control.tf([1.0], [1 / (2 * math.pi * bwa), 1.0]) if bwa else one
    cont = control.series(both, control.append(control.ss(g_filter), control.ss(a_filter)))
    return _sampled(cont, (gyro_delay, accel_delay), dt), P


@filled(_PARAMETERS)
def kalman_ss(spec: RigFile, dt: float | None = None) -> control.StateSpace:
    """Steady-state Kalman filter (3.2.3) as a discrete system: [gyro rate, array accel] -> estimates.

    Parameters
    ----------
    %(spec)s
    %(dt)s

    Returns
    -------
    control.StateSpace
        Two inputs (rate, acceleration measurements), two outputs (rate, acceleration estimates).
    """
    dt = dt or spec.loop.period_s
    est = spec.estimator
    f = steady_state(dt, est.q_jerk_deg, est.r_rate_dps2, est.r_accel_dps2, rate_only=est.rate_only)
    A, K = f.A, f.K
    if f.rate_only:
        K = np.hstack([K, np.zeros((3, 1))])
    C = A[:2]
    D = K[:2]
    return control.ss(A, K, C, D, dt)


@filled(_PARAMETERS)
def controller_ss(name: str, axis: str, spec: RigFile, gains=None) -> control.StateSpace:
    """The controller as one discrete state-space system, [w^, a^] -> u (u = -(...) inside).

    The kind's blocks (:meth:`hil.control.kind.ControllerKind.blocks`), joined with
    python-control's ``interconnect`` so shared states are shared (no transfer-function algebra,
    which loses accuracy with the estimator's high-order filter).

    Parameters
    ----------
    %(controller_gains)s

    Returns
    -------
    control.StateSpace
        Inputs [rate estimate, acceleration estimate], output the torque command (N m).
    """
    return controller_kind(name).blocks(spec, axis, gains)


@dataclass
class LoopAnalysis:
    axis: str
    controller: str
    stable: bool
    phase_margin_deg: float
    gain_margin_db: float
    crossover_hz: float
    phase_crossover_hz: float
    max_closed_loop_pole: float


def margins_frd(resp: np.ndarray, w: np.ndarray) -> tuple[float, float, float, float]:
    """Stability margins of a sampled open-loop frequency response, by python-control.

    The loops here are conditionally stable (PII2: three integrators), so below the crossover
    the phase passes -180 deg with |L| > 1 (a gain *reduction* margin). The margins reported,
    as in the thesis, are the smallest phase margin over the gain crossovers and the gain margin
    at the first phase crossover above the first gain crossover.

    Parameters
    ----------
    resp : ndarray of complex
        L(j w) at ``w``.
    w : ndarray
        Frequencies, rad/s, increasing.

    Returns
    -------
    pm : float
        Phase margin, deg.
    gm : float
        Gain margin (a ratio, not dB; inf when the phase never crosses -180 deg above crossover).
    wgc : float
        Gain crossover, rad/s.
    wpc : float
        Phase crossover, rad/s.
    """
    frd = control.frd(resp, w)
    gms, pms, _sms, wpcs, wgcs, _wms = control.stability_margins(frd, returnall=True)
    gms, pms, wpcs, wgcs = (
        np.atleast_1d(np.asarray(v, dtype=float)) for v in (gms, pms, wpcs, wgcs)
    )
    if wgcs.size == 0:
        return float("inf"), float("inf"), float("nan"), float("nan")
    i = int(np.argmin(pms))
    wgc, pm = float(wgcs[i]), float(pms[i])
    first = float(np.min(wgcs))
    above = [(wp, g) for wp, g in zip(wpcs, gms) if wp > first]
    wpc, gm = min(above) if above else (float("nan"), float("inf"))
    return pm, float(gm), wgc, float(wpc)


_ESTIMATORS: dict[tuple, tuple[control.StateSpace, control.TransferFunction]] = {}


@filled(_PARAMETERS)
def estimator_ss(axis: str, spec: RigFile) -> tuple[control.StateSpace, control.TransferFunction]:
    """Torque -> [rate^, accel^]: plant, sensors and Kalman filter in series; and the plant.

    Kept per distinct (axis, loop rate, axes, plant, estimator) tables: a design report or a
    gain search analyses many controllers on one plant.

    Parameters
    ----------
    %(plant)s

    Returns
    -------
    est : control.StateSpace
        Torque command to the two estimates, discrete.
    plant : control.TransferFunction
        The continuous torque -> rate plant.
    """
    key = (
        axis,
        spec.loop.rate_hz,
        spec.axes.model_dump_json(),
        spec.plant.model_dump_json() if spec.plant is not None else None,
        spec.estimator.model_dump_json(),
    )
    if key not in _ESTIMATORS:
        n = samples_per_tick(spec)
        dt = spec.loop.period_s
        meas, P = sensor_paths(axis, spec, dt / n)
        est = control.series(meas, kalman_ss(spec, dt / n))
        if n > 1:
            est = _lifted(est, n, dt)
        _ESTIMATORS[key] = (est, P)
    return _ESTIMATORS[key]


def _lifted(fast: control.StateSpace, n: int, dt: float) -> control.StateSpace:
    """A system at dt / n whose input is held over n of its steps, seen at dt: exact.

    x_(j+1) = A x_j + B u_j with u constant over the tick gives x_(k+1) = A^n x_k +
    (sum_(i<n) A^i) B u_k; the outputs are read at the tick (the filter's last step of it).
    """
    A, B = np.asarray(fast.A), np.asarray(fast.B)
    An, S = np.eye(A.shape[0]), np.zeros_like(A)
    for _ in range(n):
        S = S + An
        An = An @ A
    return control.ss(An, S @ B, np.asarray(fast.C), np.asarray(fast.D), dt)


_RESPONSES: dict[tuple, tuple[control.StateSpace, np.ndarray]] = {}


def _estimator_response(est: control.StateSpace, w: np.ndarray) -> np.ndarray:
    """est's frequency response at w, kept per (estimator, grid): a gain search evaluates many
    controllers on one plant and one grid. The entry holds the estimator itself, so its id
    cannot be reused by another object while the entry lives (an id alone could name a newer
    estimator after the first was collected, and return its predecessor's response)."""
    key = (id(est), w.size, float(w[0]), float(w[-1]), hash(w.tobytes()))
    hit = _RESPONSES.get(key)
    if hit is None or hit[0] is not est:
        if len(_RESPONSES) > 64:
            _RESPONSES.clear()
        hit = _RESPONSES[key] = (est, est.frequency_response(w, squeeze=False).complex)
    return hit[1]


@filled(_PARAMETERS)
def loop_response(
    name: str, axis: str, spec: RigFile, freq_hz: np.ndarray, gains=None
) -> np.ndarray:
    """The open loop at ``freq_hz``, broken where the thesis breaks it (3.4).

    Single-loop controllers (standard, sdf-lqr) at the torque command: L = -(C_w E_w + C_a E_a).
    Cascades where their kind breaks them (:meth:`hil.control.kind.ControllerKind.open_loop`):
    at the outer (speed) controller's output with the inner loop closed, which is how the
    thesis's Figs 3.25-3.28 show the "controlled system" (the load torque estimator's loop
    u = u_c - F (J a^ - D u), the inner acceleration loop u = inner (a_ref - a^)).

    Parameters
    ----------
    %(controller)s
    freq_hz : ndarray
        Frequencies, Hz (below the Nyquist frequency).
    %(gains)s

    Returns
    -------
    ndarray of complex
        L(j 2 pi f) at each frequency.
    """
    est, _P = estimator_ss(axis, spec)
    w = 2 * np.pi * freq_hz
    E = _estimator_response(est, w)  # (2, 1, n): torque -> [rate^, accel^]
    cascade = controller_kind(name).open_loop(spec, axis, freq_hz, E, gains)
    if cascade is not None:
        return cascade
    Cf = controller_ss(name, axis, spec, gains).frequency_response(w, squeeze=False).complex
    return -(Cf[0, 0] * E[0, 0] + Cf[0, 1] * E[1, 0])


@filled(_PARAMETERS)
def closed_loop_poles(name: str, axis: str, spec: RigFile, gains=None) -> np.ndarray:
    """Poles of the closed discrete loop (stable iff every one is inside the unit circle).

    Parameters
    ----------
    %(controller_gains)s

    Returns
    -------
    ndarray of complex
        The z-plane poles of plant, sensors, filter and controller in feedback.
    """
    est, _P = estimator_ss(axis, spec)
    ctrl = controller_ss(name, axis, spec, gains)
    # u = ctrl(est(u)): positive feedback of the series connection (the sign is inside ctrl)
    loop = control.series(est, ctrl)
    cl = control.feedback(loop, 1, sign=1)
    return control.poles(cl)


@filled(_PARAMETERS)
def margin_grid(spec: RigFile, points: int = 2000) -> np.ndarray:
    """The frequencies, Hz, the margins are read on: 0.1 Hz to just below Nyquist, log-spaced
    (python-control interpolates between them: 2000 or 800 points give the margins of 6000 to
    1e-3 deg and 1e-3 dB on every shipped design).

    Parameters
    ----------
    %(spec)s
    points : int, optional
        How many frequencies.

    Returns
    -------
    ndarray
        Frequencies, Hz, increasing.
    """
    return np.logspace(-1, np.log10(0.49 * spec.loop.rate_hz), points)


@filled(_PARAMETERS)
def analyze(name: str, axis: str, spec: RigFile, gains=None, points: int = 2000) -> LoopAnalysis:
    """Margins, crossovers and closed-loop stability of one controller on one axis (3.4).

    Parameters
    ----------
    %(controller_gains)s
    points : int, optional
        Frequencies of the margins' grid (:func:`margin_grid`).

    Returns
    -------
    LoopAnalysis
        Phase margin (deg), gain margin (dB), gain and phase crossovers (Hz), the largest
        closed-loop pole magnitude and whether the loop is stable.
    """
    freq = margin_grid(spec, points)
    resp = loop_response(name, axis, spec, freq, gains)
    pm, gm, wgc, wpc = margins_frd(resp, 2 * np.pi * freq)
    poles = np.abs(closed_loop_poles(name, axis, spec, gains))
    max_pole = float(poles.max()) if poles.size else 0.0
    return LoopAnalysis(
        axis=axis,
        controller=name,
        stable=bool(max_pole < 1.0 - 1e-9),
        phase_margin_deg=float(pm),
        gain_margin_db=float(20 * np.log10(gm)) if np.isfinite(gm) else float("inf"),
        crossover_hz=float(wgc / (2 * np.pi)),
        phase_crossover_hz=float(wpc / (2 * np.pi)),
        max_closed_loop_pole=max_pole,
    )


@filled(_PARAMETERS)
def stiffness(name: str, axis: str, spec: RigFile, freq_hz: np.ndarray) -> np.ndarray:
    """Dynamic stiffness |D / theta| over frequency (2.108, 2.121).

    (1 + L_u) / P_theta, with L_u the loop broken at the plant input, where the disturbance
    torque enters.

    Parameters
    ----------
    %(controller)s
    freq_hz : ndarray
        Frequencies, Hz.

    Returns
    -------
    ndarray
        N m/rad at each frequency.
    """
    est, P = estimator_ss(axis, spec)
    w = 2 * np.pi * freq_hz
    E = _estimator_response(est, w)
    Cf = controller_ss(name, axis, spec).frequency_response(w, squeeze=False).complex
    L = -(Cf[0, 0] * E[0, 0] + Cf[0, 1] * E[1, 0])
    Pw = np.asarray(P(1j * w)).reshape(-1)
    return np.abs((1 + L) * 1j * w / Pw)


@filled(_PARAMETERS)
def friction_error_std(name: str, axis: str, spec: RigFile, base_hz: float) -> float:
    """Predicted std of the stabilization error caused through the bearing's Coulomb friction.

    From the linear loop alone (3.5.3): a sinusoidal base motion at ``base_hz`` makes the
    friction torque a square wave of amplitude F_c (it keeps its size and changes direction twice
    a cycle): odd harmonics 4 F_c / (pi k) at k base_hz, each divided by the dynamic stiffness
    |D / theta| at its frequency, summed in power up to Nyquist. Sensor noise, the stick phase
    at each reversal and nonlinear parts (saturation, the dob-ff friction feedforward) are not in
    it; on the shipped rig it is within 2 %% of the simulated figure for the standard controller
    (tests/test_design.py).

    Parameters
    ----------
    %(controller)s
    base_hz : float
        Frequency of the base motion, Hz.

    Returns
    -------
    float
        Standard deviation of the stabilization error, rad.
    """
    fc = getattr(spec.axes, axis).coulomb_friction_nm
    nyquist = 0.5 * spec.loop.rate_hz
    k = np.arange(1, int(0.98 * nyquist / base_hz) + 1, 2, dtype=float)
    amp = 4.0 * fc / (np.pi * k) / stiffness(name, axis, spec, base_hz * k)
    return float(np.sqrt(0.5 * np.sum(amp * amp)))


@filled(_PARAMETERS)
def design_report(spec: RigFile, axes=("az", "el"), controllers=None, progress=None) -> list[dict]:
    """What ``hil design --json`` prints: one object per axis and controller.

    Parameters
    ----------
    %(spec)s
    axes : sequence of {'az', 'el'}, optional
        The axes (default both).
    controllers : sequence of str, optional
        Controller names (default: every controller the rig file configures).
    progress : callable, optional
        Called with (axis, controller) as each row begins.

    Returns
    -------
    list of dict
        Per axis and controller: gains, margins, crossovers, stability, the thesis's margins,
        the predicted Table 3.1 friction errors, the fallback's margins and the margins at
        the structural stiffness's ends (:func:`margins_at_stiffness`).
    """
    from hil.control.design import make_controller

    rows = []
    fallbacks: dict[tuple, LoopAnalysis] = {}  # lte, accel-loop, sdf-lqr share one standard law
    present = configured(spec)
    for axis in axes:
        for name in [n for n in controllers or present if n in present]:
            if progress is not None:
                progress(axis, name)
            kind = controller_kind(name)
            a = analyze(name, axis, spec)
            ctl = make_controller(name, axis, spec, spec.loop.period_s)
            thesis = THESIS_MARGINS.get((axis, name), (None, None))
            # the standard law the controller falls back to (array invalid; dob-ff: the bearing
            # not driven) with the gains it falls back with
            std = kind.fallback_gains(spec, axis)
            if std is None:
                fb = a
            else:
                key = (axis, std.kp, std.ki, std.kv)
                if key not in fallbacks:
                    fallbacks[key] = analyze("standard", axis, spec, gains=std)
                fb = fallbacks[key]
            rows.append(
                {
                    "axis": axis,
                    "controller": name,
                    "stable": a.stable,
                    "margins_at_stiffness": margins_at_stiffness(name, axis, spec),
                    "phase_margin_deg": a.phase_margin_deg,
                    "gain_margin_db": a.gain_margin_db,
                    "crossover_hz": a.crossover_hz,
                    "phase_crossover_hz": a.phase_crossover_hz,
                    "max_closed_loop_pole": a.max_closed_loop_pole,
                    "gains": kind.report_gains(ctl),
                    "torque_limit_nm": torque_limit(spec, axis),
                    "thesis_phase_margin_deg": thesis[0],
                    "thesis_gain_margin_db": thesis[1],
                    "fallback_phase_margin_deg": fb.phase_margin_deg,
                    "fallback_gain_margin_db": fb.gain_margin_db,
                    "fallback_stable": fb.stable,
                    # the Table 3.1 frequencies; a friction feedforward is not linear
                    "predicted_std_urad": None
                    if not kind.linear
                    else {
                        str(f): 1e6 * friction_error_std(name, axis, spec, f)
                        for f in FREQUENCIES_HZ
                    },
                }
            )
    return rows


STIFFNESS_SCALES = (0.65, 1.35)
"""The structural stiffness the designs are checked at, times the identified one: the
robustness sweep's range (its mode frequencies +-20 %, stiffness 0.64-1.44)."""


@filled(_PARAMETERS)
def with_stiffness(spec: RigFile, axis: str, scale: float) -> RigFile | None:
    """The rig file with the axis's structural stiffness times ``scale``.

    Parameters
    ----------
    %(plant)s
    scale : float
        The factor on the axis body's ``stiffness_nm_per_rad``.

    Returns
    -------
    RigFile or None
        A copy (the designs unchanged); None for a rig without a software plant.
    """
    pl = spec.plant
    if pl is None:
        return None
    body = "azimuth" if axis == "az" else "elevation"
    b = getattr(pl, body)
    b = b.model_copy(update={"stiffness_nm_per_rad": b.stiffness_nm_per_rad * scale})
    return spec.model_copy(update={"plant": pl.model_copy(update={body: b})})


@filled(_PARAMETERS)
def margins_at_stiffness(name: str, axis: str, spec: RigFile) -> dict | None:
    """The design's margins on plants whose structural stiffness is :data:`STIFFNESS_SCALES`
    times the rig file's (the designs stay; only the plant changes).

    Parameters
    ----------
    %(controller)s

    Returns
    -------
    dict or None
        {"0.65": {"stable", "phase_margin_deg", "gain_margin_db"}, "1.35": {...}}; None for a
        rig without a software plant (a bench's stiffness is what it is).
    """
    out = {}
    for scale in STIFFNESS_SCALES:
        trial = with_stiffness(spec, axis, scale)
        if trial is None:
            return None
        a = analyze(name, axis, trial)
        out[f"{scale:g}"] = {
            "stable": a.stable,
            "phase_margin_deg": a.phase_margin_deg,
            "gain_margin_db": a.gain_margin_db,
        }
    return out


@filled(_PARAMETERS)
def plot_design(spec: RigFile, rows: list[dict], out_dir) -> None:
    """Open-loop Bode plots (cf. Figs 3.23-3.30) and dynamic stiffness plots, one PNG each.

    Parameters
    ----------
    %(spec)s
    rows : list of dict
        A :func:`design_report` result.
    out_dir : path-like
        Folder for the PNG files (created when missing).
    """
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    dt = spec.loop.period_s
    freq = np.logspace(0, np.log10(0.49 / dt), 800)
    for r in rows:
        axis, name = r["axis"], r["controller"]
        L = loop_response(name, axis, spec, freq)
        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        ax[0].semilogx(freq, 20 * np.log10(np.abs(L)))
        ax[0].axhline(0, color="grey", lw=0.5)
        ax[0].set_ylabel("|L|, dB")
        ax[0].set_title(
            f"{axis} {name}: open loop, PM {r['phase_margin_deg']:.1f} deg, "
            f"GM {r['gain_margin_db']:.1f} dB (thesis {r['thesis_phase_margin_deg']}"
            f" / {r['thesis_gain_margin_db']})"
        )
        ax[1].semilogx(freq, np.degrees(np.unwrap(np.angle(L))))
        ax[1].axhline(-180, color="grey", lw=0.5)
        ax[1].set_ylabel("phase, deg")
        ax[1].set_xlabel("frequency, Hz")
        for a in ax:
            a.grid(True, which="both", lw=0.3)
        fig.tight_layout()
        fig.savefig(out / f"bode-{axis}-{name}.png", dpi=100)
        plt.close(fig)
        fig, a = plt.subplots(figsize=(8, 4))
        a.loglog(freq, stiffness(name, axis, spec, freq))
        a.set_xlabel("frequency, Hz")
        a.set_ylabel("|D / theta|, N m/rad")
        a.set_title(f"{axis} {name}: dynamic stiffness (eq. 2.108 / 2.121)")
        a.grid(True, which="both", lw=0.3)
        fig.tight_layout()
        fig.savefig(out / f"stiffness-{axis}-{name}.png", dpi=100)
        plt.close(fig)

"""Designing the thesis's controllers from a rig file (pure numerics: scipy, python-control).

``make_controller(name, axis, spec, dt)`` builds a per-axis controller of :mod:`hil.control.laws`
by name; every gain is computed here from the rig file's parameters and weights.

State-derivative-feedback LQR (2.4.4), done so that it is well posed. The thesis's plant per
axis, J omega' = u, with the state x = [int theta, theta, omega] and the cost
J = int (x'^T Q x' + u R u) dt, Q = diag(q_angle, q_rate, q_accel) on x' = [theta, omega, alpha],
is a standard LQR with cross term: x' = A x + B u gives

    x'^T Q x' + u R u = x^T (A^T Q A) x + 2 x^T (A^T Q B) u + u (R + B^T Q B) u,

i.e. Q' = A^T Q A, R' = R + B^T Q B, N = A^T Q B. A is singular, so the reciprocal-state-space
ARE (2.146) does not exist; and Q' = diag(0, q_angle, q_rate) leaves the int-theta mode (an
eigenvalue at 0) unpenalized, so not even this LQR has a stabilizing solution as it stands.
We add the weight q_integral on int theta, the smallest change that makes (A, Q') detectable;
the continuous Riccati equation (scipy, as python-control's ``lqr``) gives the optimal u = -K_x x.

Pure derivative feedback u = -K_d x' cannot realize it: x' = [theta, omega, alpha] carries no
information on int theta (the only K_d with K_d (A - B K_x) = K_x is [0, 0, -J], for which
1 + K_d B = 0). The acceleration enters instead as the "electronic inertia" K_alpha (2.4.3):

    u = -(1 + K_alpha/J) K_x x - K_alpha alpha.

With the measured alpha = (u + D)/J this is u = -K_x x - K_alpha/(J + K_alpha) D: the design's
closed loop exactly (nominal poles unchanged, tested), and a disturbance is met at once by the
fraction K_alpha/(J + K_alpha) of itself. K_alpha = ratio * J comes from the rig file; the loop's
margins (with the sensor delays) bound it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from typing import TYPE_CHECKING

import numpy as np

from hil.control.laws import (
    AccelerationLoopController,
    CoulombFrictionFeedforward,
    LoadTorqueController,
    StandardController,
    FrictionCompensated,
    StateDerivativeController,
)

from hil.control.names import (  # noqa: F401 - re-exported: the names live in a light module
    CONTROLLER_NAMES,
    CONTROLLER_TABLES,
    ControllerName,
    missing_table,
    torque_limit,
)

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


def lte_filter(spec: RigFile, dt: float) -> np.ndarray:
    """The load torque estimator's Butterworth low-pass (3.4.2) as second-order sections."""
    from scipy import signal  # here: a run of a controller without filters never pays for it

    c = spec.controllers.lte
    fs = 1.0 / dt
    order, wn = signal.buttord(
        c.passband_hz, c.stopband_hz, c.passband_ripple_db, c.stopband_attenuation_db, fs=fs
    )
    return signal.butter(order, wn, fs=fs, output="sos")


def lte_delay_ticks(spec: RigFile, dt: float) -> float:
    """The estimator's model G'_md of the path from torque command to measured acceleration
    (2.117), as a delay in ticks: half a tick for the output's zero-order hold (its average
    delay), the drive's and the accelerometers' lags, and the accelerometers' transport delay."""
    pl = spec.plant
    if pl is None:
        return 0.0015 / dt + 0.5
    lag = pl.drive_time_constant_s
    if pl.accel_bandwidth_hz:
        lag += 1.0 / (2 * math.pi * pl.accel_bandwidth_hz)
    return (pl.accel_delay_s + lag) / dt + 0.5


def accel_notch(hz: float, q: float, dt: float):
    """A notch on the acceleration feedback at a structural resonance (None when hz = 0)."""
    from scipy import signal  # here: a run of a controller without filters never pays for it

    if hz <= 0:
        return None
    b, a = signal.iirnotch(hz, q, fs=1.0 / dt)
    return signal.tf2sos(b, a)


def binomial_q(hz: float, order: int, dt: float) -> np.ndarray:
    """Q(s) = 1/(tau s + 1)^order, tau = 1/(2 pi hz), by the bilinear transform, as sections.

    The low-order, non-overshooting Q filter of disturbance-observer practice (Umeno and Hori,
    IEEE Trans. Ind. Electron. 38(5), 1991): far less group delay than the thesis's Butterworth.
    """
    from scipy import signal  # here: a run of a controller without filters never pays for it

    tau = 1.0 / (2 * np.pi * hz)
    num, den = [1.0], np.poly1d([1.0])
    for _ in range(order):
        den = den * np.poly1d([tau, 1.0])
    b, a = signal.bilinear(num, den.coeffs, fs=1.0 / dt)
    return signal.tf2sos(b, a)


def dob_parts(spec: RigFile, axis: str, dt: float, table: str = "dob"):
    """(scaled standard gains, Q sections, delay ticks, output notch sections) of ``dob``
    (``table="dob_ff"``: of ``dob-ff``); the PII2 is the standard's times gain_scale, its ki and
    kv also times integral_scale and double_scale."""
    cfg = getattr(getattr(spec.controllers, table), axis)
    std = getattr(spec.controllers.standard, axis)
    gains = type(std)(
        kp=std.kp * cfg.gain_scale,
        ki=std.ki * cfg.gain_scale * cfg.integral_scale,
        kv=std.kv * cfg.gain_scale * cfg.double_scale,
    )
    return (
        gains,
        binomial_q(cfg.q_filter_hz, cfg.q_order, dt),
        lte_delay_ticks(spec, dt),
        accel_notch(cfg.output_notch_hz, cfg.output_notch_q, dt),
    )


@dataclass
class AccelLoopGains:
    kp: float
    ki: float
    kv: float
    ka: float
    kai: float
    notch: object = None


def accel_loop_gains(spec: RigFile, axis: str, dt: float | None = None) -> AccelLoopGains:
    """Inner-loop gain Ka = ratio * J; outer PII2 = standard * (J + Ka)/(J Ka) (eq. 2.120), its
    ki and kv times the table's outer_integral_scale and outer_double_scale; the notch
    discretized at ``dt`` (default the loop's period)."""
    cfg = getattr(spec.controllers.accel_loop, axis)
    J = getattr(spec.axes, axis).inertia_kgm2
    std = getattr(spec.controllers.standard, axis)
    ka = cfg.inertia_ratio * J
    scale = cfg.outer_gain_scale * (J + ka) / (J * ka)
    return AccelLoopGains(
        std.kp * scale,
        std.ki * scale * cfg.outer_integral_scale,
        std.kv * scale * cfg.outer_double_scale,
        ka,
        ka * 2 * np.pi * cfg.inner_integral_hz,
        accel_notch(cfg.accel_notch_hz, cfg.accel_notch_q, dt or spec.loop.period_s),
    )


@dataclass
class SdfLqrDesign:
    k_x: np.ndarray  # optimal state feedback on [int theta, theta, omega]
    k_alpha: float  # electronic inertia, N m per rad/s^2
    poles: np.ndarray  # closed-loop poles of the design, rad/s
    A: np.ndarray
    B: np.ndarray

    @property
    def gains(self) -> np.ndarray:
        """[k_int, k_theta, k_omega, k_alpha] of u = -(k_int int theta + k_theta theta +
        k_omega omega + k_alpha alpha), i.e. (1 + K_alpha/J) K_x and K_alpha."""
        scale = 1.0 + self.k_alpha * self.B[2, 0]
        return np.append(scale * self.k_x, self.k_alpha)


def sdf_lqr_design(
    inertia: float,
    q_angle: float,
    q_rate: float,
    q_accel: float,
    q_integral: float,
    r: float,
    inertia_ratio: float = 0.0,
) -> SdfLqrDesign:
    """The well-posed state-derivative LQR of this module's docstring: the continuous Riccati
    equation with the cross term (scipy's ``solve_continuous_are``, which python-control's lqr
    calls without slycot; a test pins the two to 1e-9; python-control itself loads matplotlib), K = R^-1 (B' P + N')."""
    from scipy.linalg import solve_continuous_are

    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    B = np.array([[0.0], [0.0], [1.0 / inertia]])
    Q = np.diag([q_angle, q_rate, q_accel])
    Qp = A.T @ Q @ A + np.diag([q_integral, 0.0, 0.0])
    Rp = np.array([[r]]) + B.T @ Q @ B
    N = A.T @ Q @ B
    P = solve_continuous_are(A, B, Qp, Rp, s=N)
    K = np.linalg.solve(Rp, B.T @ P + N.T)
    poles = np.linalg.eigvals(A - B @ K)
    return SdfLqrDesign(np.asarray(K).ravel(), inertia_ratio * inertia, poles, A, B)


def sdf_lqr_for(spec: RigFile, axis: str, table: str = "sdf_lqr") -> SdfLqrDesign:
    """The state-derivative LQR of ``[controllers.<table>.<axis>]`` (sdf_lqr or sdf_ff)."""
    w = getattr(getattr(spec.controllers, table), axis)
    return sdf_lqr_design(
        getattr(spec.axes, axis).inertia_kgm2,
        w.q_angle,
        w.q_rate,
        w.q_accel,
        w.q_integral,
        w.r,
        w.inertia_ratio,
    )


def friction_feedforward(cfg, dt: float) -> CoulombFrictionFeedforward:
    """The friction feedforward of a ``dob-ff`` or ``sdf-ff`` table (FrictionFeedforwardFields)."""
    return CoulombFrictionFeedforward(
        cfg.coulomb_nm,
        cfg.band_radps,
        cfg.lead_s,
        cfg.engage_radps,
        cfg.hold_s,
        dt,
        cfg.release_radps,
        cfg.gate_hz,
        cfg.ramp_s,
        cfg.sign_hz,
        cfg.align_s,
    )


def make_controller(name: str, axis: str, spec: RigFile, dt: float):
    """A per-axis controller of :mod:`hil.control.laws` by name, from the rig file."""
    if name not in CONTROLLER_TABLES:
        raise ValueError(f"controller = {name!r}: allowed {', '.join(CONTROLLER_NAMES)}")
    why = missing_table(spec, name)
    if why:
        raise ValueError(why)
    limit = torque_limit(spec, axis)
    std = StandardController.from_gains(getattr(spec.controllers.standard, axis), dt, limit)
    if name == "standard":
        return std
    if name == "lte":
        return LoadTorqueController(
            std,
            getattr(spec.axes, axis).inertia_kgm2,
            lte_filter(spec, dt),
            lte_delay_ticks(spec, dt),
        )
    if name == "accel-loop":
        g = accel_loop_gains(spec, axis, dt)
        return AccelerationLoopController(g.kp, g.ki, g.kv, g.ka, g.kai, dt, limit, std, g.notch)
    if name in ("sdf-lqr", "sdf-ff"):
        table = CONTROLLER_TABLES[name]
        k = sdf_lqr_for(spec, axis, table).gains
        w = getattr(getattr(spec.controllers, table), axis)
        sdf = StateDerivativeController(
            k[0],
            k[1],
            k[2],
            k[3],
            dt,
            limit,
            std,
            accel_notch(w.accel_notch_hz, w.accel_notch_q, dt),
        )
        return sdf if name == "sdf-lqr" else FrictionCompensated(sdf, friction_feedforward(w, dt))
    if name in ("dob", "dob-ff"):
        gains, q, delay, notch = dob_parts(spec, axis, dt, CONTROLLER_TABLES[name])
        friction = None
        if name == "dob-ff":
            friction = friction_feedforward(getattr(spec.controllers.dob_ff, axis), dt)
        return LoadTorqueController(
            StandardController.from_gains(gains, dt, limit),
            getattr(spec.axes, axis).inertia_kgm2,
            q,
            delay,
            notch,
            friction,
        )
    raise ValueError(f"controller = {name!r}: allowed {', '.join(CONTROLLER_NAMES)}")

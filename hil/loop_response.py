"""Frequency response of the standard rate loop, for margins (pure numerics; python-control).

The open loop broken at the torque command, evaluated at z = exp(j w T) for the discrete parts
and at s = j w for the continuous plant (valid below the Nyquist frequency):

    L = C(z) * Kf(z, w) * ZOH(w) * exp(-j w tau) * Gmd / (J s)          (cf. eq. 2.107)

C is the discrete PII2 exactly as :class:`hil.controllers.PII2RateController` computes it,
Kf the steady-state Kalman filter's response from the true rate (seen by the gyro as w and by
the array as s*w, both delayed by tau) to its rate estimate (:func:`hil.filter_analysis.motion_response`;
the gains do not depend on the covariances' units), ZOH the zero-order hold. The drive
gain Gmd cancels because the gains are in N m.
"""

from __future__ import annotations

import control
import numpy as np

from hil.filter_analysis import motion_response, steady_state


def pii2_response(omega: np.ndarray, dt: float, kp: float, ki: float, kv: float) -> np.ndarray:
    z = np.exp(1j * omega * dt)
    integ = dt * z / (z - 1.0)
    return kp + ki * integ + kv * integ * integ


def standard_open_loop(omega: np.ndarray, dt: float, inertia: float, gains, est_spec,
                       delay_s: float) -> np.ndarray:
    """Open-loop frequency response L(j omega) of the standard controller on a rigid axis."""
    s = 1j * omega
    kalman = steady_state(dt, est_spec.q_jerk_deg, est_spec.r_rate_dps2, est_spec.r_accel_dps2,
                          rate_only=est_spec.kind == "rate-only")
    h_rate, _ = motion_response(kalman, omega / (2 * np.pi))
    kf = h_rate * np.exp(-s * delay_s)
    zoh = (1.0 - np.exp(-s * dt)) / (s * dt)
    plant = 1.0 / (inertia * s)
    return pii2_response(omega, dt, gains.kp, gains.ki, gains.kv) * kf * zoh * plant


def margins(omega: np.ndarray, response: np.ndarray) -> dict:
    """Gain margin (dB), phase margin (deg) and their frequencies (Hz), by python-control."""
    frd = control.frd(response, omega)
    gm, pm, _sm, w_pc, w_gc, _w_sm = control.stability_margins(frd)
    return {
        "gain_margin_db": float(20 * np.log10(gm)) if np.isfinite(gm) and gm > 0 else float("inf"),
        "phase_margin_deg": float(pm),
        "crossover_hz": float(w_gc / (2 * np.pi)),
        "phase_crossover_hz": float(w_pc / (2 * np.pi)),
    }


def default_omega(dt: float, n: int = 4000) -> np.ndarray:
    """Log-spaced frequencies from 0.1 Hz to just below Nyquist, rad/s."""
    return 2 * np.pi * np.logspace(-1, np.log10(0.49 / dt), n)

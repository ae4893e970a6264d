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

from hil.filter_analysis import measurement_responses, steady_state


def pii2_response(omega: np.ndarray, dt: float, kp: float, ki: float, kv: float) -> np.ndarray:
    z = np.exp(1j * omega * dt)
    integ = dt * z / (z - 1.0)
    return kp + ki * integ + kv * integ * integ


def axis_plant(s: np.ndarray, axis: str, spec) -> np.ndarray:
    """Motor torque -> inertial rate of the sensor body, per axis (the decoupled plant model).

    Azimuth: the sensors sit beyond the compliance (non-collocated two-mass system, 3.3.6:
    a resonance); elevation: on the driven body, with a compliant appendage (collocated: an
    anti-resonance, then a resonance). A rigid inertia where the rig file gives no compliance.
    """
    pl = spec.plant
    if pl is None:
        return 1.0 / (getattr(spec.axes, axis).inertia_kgm2 * s)
    from hil.plant import PlantParameters
    from hil import gimbal_dynamics as gd

    p = PlantParameters(spec).p
    if axis == "az":
        jm, jl, k, c = p[gd.P_J_AZ_M], p[gd.P_J_AZ_L], p[gd.P_K1], p[gd.P_C1]
        if k == 0:
            return 1.0 / ((jm + jl) * s)
        return (c * s + k) / (s * (jm * jl * s * s + (jm + jl) * (c * s + k)))
    jm, ja, k, c = p[gd.P_J_EL_M], p[gd.P_J_EL_A], p[gd.P_K3], p[gd.P_C3]
    if k == 0:
        return 1.0 / ((jm + ja) * s)
    return (ja * s * s + c * s + k) / (s * (jm * ja * s * s + (jm + ja) * (c * s + k)))


def standard_open_loop(omega: np.ndarray, spec, axis: str, gains=None) -> np.ndarray:
    """Open-loop frequency response L(j omega) of the standard controller on one axis.

    Sensor paths as the software plant has them: gyro delay and first-order bandwidth,
    accelerometer delay, each into its own input of the steady-state Kalman filter; the drive's
    first-order lag; the zero-order hold of the output. Bench rigs (no [plant]) use the thesis's
    1.5 ms on both paths and a rigid inertia.
    """
    dt = 1.0 / spec.loop.rate_hz
    gains = gains or getattr(spec.controllers.standard, axis)
    est = spec.estimator
    s = 1j * omega
    pl = spec.plant
    gyro_delay = pl.gyro_delay_s if pl else 0.0015
    accel_delay = pl.accel_delay_s if pl else 0.0015
    bw = pl.gyro_bandwidth_hz if pl else 0.0
    drive_tau = pl.drive_time_constant_s if pl else 0.0
    kalman = steady_state(dt, est.q_jerk_deg, est.r_rate_dps2, est.r_accel_dps2,
                          rate_only=est.kind == "rate-only")
    h_rate, h_accel = measurement_responses(kalman, omega / (2 * np.pi))
    gyro = np.exp(-s * gyro_delay) / (1.0 + s / (2 * np.pi * bw) if bw else 1.0)
    accel = np.exp(-s * accel_delay) * s
    sensing = h_rate * gyro + h_accel * accel
    zoh = (1.0 - np.exp(-s * dt)) / (s * dt)
    drive = 1.0 / (1.0 + s * drive_tau)
    return (pii2_response(omega, dt, gains.kp, gains.ki, gains.kv) * sensing * zoh * drive
            * axis_plant(s, axis, spec))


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

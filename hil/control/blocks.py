"""Discrete blocks of the controllers for the loop model (python-control), at the loop's period.

Each is exactly what :mod:`hil.control.laws` computes per tick: the integrators are
x_k = x_{k-1} + e_k dt (I = dt z / (z - 1)), the filters scipy's second-order sections.
"""

from __future__ import annotations

import control
import numpy as np
from scipy import signal

from hil.control.laws import delay_taps


def pii2(kp: float, ki: float, kv: float, dt: float) -> control.StateSpace:
    """kp + ki I + kv I^2 (eq. 2.106): minimal, 2 states."""
    num = (
        kp * np.array([1.0, -2.0, 1.0])
        + ki * dt * np.array([1.0, -1.0, 0.0])
        + kv * dt * dt * np.array([1.0, 0.0, 0.0])
    )
    return control.ss(control.tf(num, [1.0, -2.0, 1.0], dt))


def pi(ka: float, kai: float, dt: float) -> control.StateSpace:
    """ka + kai I (the inner acceleration loop's PI, eq. 2.122)."""
    return control.ss(
        control.tf(ka * np.array([1.0, -1.0]) + kai * dt * np.array([1.0, 0.0]), [1.0, -1.0], dt)
    )


def sos(sections, dt: float) -> control.StateSpace:
    """A cascade of second-order sections."""
    return control.ss(*signal.zpk2ss(*signal.sos2zpk(sections)), dt)


def notch(sections, dt: float) -> control.StateSpace:
    """A notch's sections, or the identity for none (``None``)."""
    if sections is None:
        return control.ss([], [], [], [[1.0]], dt)
    return sos(sections, dt)


def delay(ticks: float, dt: float) -> control.StateSpace:
    """A delay of ``ticks`` (fractional: interpolated as :func:`hil.control.laws.delay_taps`)."""
    n, f = delay_taps(ticks)
    den = np.zeros(n + 2)
    den[0] = 1.0
    return control.ss(control.tf([1.0 - f, f], den, dt))


def delay_response(ticks: float, w: np.ndarray, dt: float) -> np.ndarray:
    """The frequency response of :func:`delay` at ``w`` (rad/s)."""
    n, f = delay_taps(ticks)
    zi = np.exp(-1j * w * dt)
    return (1.0 - f) * zi**n + f * zi ** (n + 1)


def response(sys: control.StateSpace, w: np.ndarray) -> np.ndarray:
    """A SISO block's frequency response at ``w`` (rad/s)."""
    return sys.frequency_response(w, squeeze=False).complex[0, 0]


def sos_response(sections, freq_hz: np.ndarray, dt: float) -> np.ndarray | float:
    """Second-order sections' response at ``freq_hz`` (1 for none)."""
    if sections is None:
        return 1.0
    return signal.sosfreqz(sections, worN=freq_hz, fs=1.0 / dt)[1]


def named(sys: control.StateSpace, dt: float, inputs, outputs, name: str) -> control.StateSpace:
    """``sys`` with signal names for python-control's ``interconnect``."""
    return control.ss(sys.A, sys.B, sys.C, sys.D, dt, inputs=inputs, outputs=outputs, name=name)


def gain(matrix, dt: float, inputs, outputs, name: str) -> control.StateSpace:
    """A static gain (a summing junction) for ``interconnect``."""
    return control.ss([], [], [], matrix, dt, inputs=inputs, outputs=outputs, name=name)

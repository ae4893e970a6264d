"""The controllers' digital filters as second-order sections, designed in closed form.

Three designs: the load torque estimator's Butterworth low-pass with scipy's order selection
(``buttord``), the disturbance observer's binomial Q filter 1/(tau s + 1)^n, and the resonance
notch (``iirnotch``), each by the bilinear transform. The poles are known in closed form, so the
sections are written down directly instead of found as roots of a polynomial (which LAPACK's
eigenvalue solver would do, with last bits that differ from CPU to CPU; a repeated pole such as
the binomial filter's is also badly conditioned as a root, ~1e-8 off). Every transcendental is
:mod:`hil.portable_math`'s, so a design has the same bits on every machine, and no run imports
``scipy.signal`` (1.4 s here). Sections are rows [b0, b1, b2, 1, a1, a2] ordered as scipy's
``zpk2sos`` orders them (the poles nearest the unit circle last), the gain in the first; the
tests hold each design to scipy's frequency response.
"""

from __future__ import annotations

import math

import numpy as np

from hil import portable_math as pm


def butterworth_order(passband_hz: float, stopband_hz: float, ripple_db: float,
                      attenuation_db: float, fs: float) -> tuple[int, float]:  # fmt: skip
    """The lowest order that keeps ``ripple_db`` in the pass band and ``attenuation_db`` in the
    stop band, and its prewarped natural frequency (rad/s at the bilinear transform's fs = 2),
    as scipy's ``buttord`` (digital, low-pass) chooses them."""
    passb = pm.tan(math.pi * passband_hz / fs)  # prewarped, as buttord: tan(pi wp / 2), wp = 2f/fs
    stopb = pm.tan(math.pi * stopband_hz / fs)
    gstop = pm.power(10.0, 0.1 * abs(attenuation_db))
    gpass = pm.power(10.0, 0.1 * abs(ripple_db))
    order = int(
        math.ceil(pm.log10((gstop - 1.0) / (gpass - 1.0)) / (2.0 * pm.log10(stopb / passb)))
    )
    w0 = pm.power(gpass - 1.0, -1.0 / (2.0 * order))
    return order, w0 * passb


def butterworth_lowpass(passband_hz: float, stopband_hz: float, ripple_db: float,
                        attenuation_db: float, fs: float) -> np.ndarray:  # fmt: skip
    """The Butterworth low-pass of :func:`butterworth_order` (scipy's ``butter(order, wn,
    fs=fs, output="sos")`` after ``buttord``): analog poles -wc e^(j pi m / 2N) with wc = 4 WN
    at the transform's fs = 2 (2 fs = 4), all N zeros at z = -1."""
    order, wn = butterworth_order(passband_hz, stopband_hz, ripple_db, attenuation_db, fs)
    wc = 4.0 * wn
    poles = []  # (re, im) of the analog poles with im >= 0, the real one (odd N) first
    for m in range(order - 1, -1, -2):  # m = N-1, N-3, ... >= 0: one of each conjugate pair
        theta = math.pi * m / (2.0 * order)
        poles.append((-wc * pm.cos(theta), wc * pm.sin(theta)))
    poles.reverse()  # the real pole (m = 0), then the pairs away from the real axis
    return _bilinear_sections(poles, pm.power(wc, float(order)), 4.0)


def binomial_lowpass(hz: float, order: int, fs: float) -> np.ndarray:
    """Q(s) = 1/(tau s + 1)^order, tau = 1/(2 pi hz), by the bilinear transform (2 fs): the
    pole -1/tau ``order`` times, all zeros at z = -1."""
    a = 2.0 * math.pi * hz  # 1 / tau
    poles = [(-a, 0.0)] * ((order + 1) // 2)
    return _bilinear_sections(poles, pm.power(a, float(order)), 2.0 * fs, order)


def notch(hz: float, q: float, fs: float) -> np.ndarray:
    """The second-order notch at ``hz`` with quality ``q`` (scipy's ``iirnotch``): zeros on the
    unit circle at hz, -3 dB bandwidth hz / q."""
    w0 = 2.0 * math.pi * hz / fs
    beta = pm.tan(0.5 * w0 / q)
    gain = 1.0 / (1.0 + beta)
    c = pm.cos(w0)
    return np.array([[gain, -2.0 * c * gain, gain, 1.0, -2.0 * gain * c, 2.0 * gain - 1.0]])


def _bilinear_sections(poles, k: float, fs2: float, order: int | None = None) -> np.ndarray:
    """Sections of k / prod (s - p) under s = fs2 (z - 1)/(z + 1): ``poles`` one of each
    conjugate pair (im > 0) or a real one (im = 0: a pair of two equal real poles unless it is
    the odd one of ``order``), nearest the real axis first; the gain k / prod(fs2 - p) goes
    into the first section."""
    n = order if order is not None else sum(1 if im == 0.0 else 2 for _re, im in poles)
    rows = []
    denom = 1.0
    left = n
    for re, im in poles:
        # z = (fs2 + p) / (fs2 - p) in real arithmetic, and |fs2 - p|^2
        x1, x2 = fs2 + re, fs2 - re
        d = x2 * x2 + im * im
        zr = (x1 * x2 - im * im) / d
        if im == 0.0 and (left % 2 == 1 or order is None):
            rows.append([1.0, 1.0, 0.0, 1.0, -zr, 0.0])  # one real pole, one zero at -1
            denom *= x2
            left -= 1
        else:
            if im == 0.0:
                zz = zr * zr
            else:
                zz = (x1 * x1 + im * im) / d
            rows.append([1.0, 2.0, 1.0, 1.0, -2.0 * zr, zz])
            denom *= d if im != 0.0 else x2 * x2
            left -= 2
    if n % 2 == 1 and len(rows) > 1:  # scipy's pairing: the first section takes two zeros at
        rows[0][:3] = [1.0, 2.0, 1.0]  # -1 with its one pole, the last one zero with its two
        rows[-1][:3] = [1.0, 1.0, 0.0]
    sos = np.array(rows)
    sos[0, :3] *= k / denom
    return sos

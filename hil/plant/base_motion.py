"""Tabulated base motions: chirps, band-limited random motion and recorded motion (pure, no I/O).

Each function returns a (3, N) array of value, rate and acceleration of one DOF sampled every
``TABLE_DT`` seconds, starting at zero displacement, for :class:`hil.plant.model.BaseMotionArrays`.
Positions are built on a 4x finer grid and differentiated there by central differences
(second order: relative error (w h)^2 / 6 ~ 3e-5 at 10 Hz), then subsampled. Starts and ends are
tapered with raised-cosine ramps so that rate and acceleration start and end at zero (the
platform is never asked for a step in velocity).
"""

from __future__ import annotations

import math

import numpy as np

TABLE_DT = 1e-3
"""Sample interval of the tables (s); the plant interpolates linearly between samples."""
_FINE = 4


def _taper(n: int, dt: float, taper_s: float) -> np.ndarray:
    w = np.ones(n)
    m = min(int(round(taper_s / dt)), n // 2)
    if m > 0:
        ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(m) / m)
        w[:m] = ramp
        w[n - m :] = ramp[::-1]
    return w


def _table(pos_fine: np.ndarray, dt: float) -> np.ndarray:
    vel = np.gradient(pos_fine, dt)
    acc = np.gradient(vel, dt)
    return np.stack([pos_fine, vel, acc])[:, ::_FINE].copy()


def chirp_table(
    amplitude: float,
    f_start_hz: float,
    f_end_hz: float,
    sweep_s: float,
    law: str = "linear",
    taper_s: float = 0.5,
) -> np.ndarray:
    """A swept sine of half-amplitude ``amplitude`` from f_start to f_end over sweep_s
    (instantaneous frequency linear or exponential in time), tapered at both ends."""
    dt = TABLE_DT / _FINE
    t = np.arange(int(round(sweep_s / dt)) + 1) * dt
    phase: np.ndarray
    if law == "linear":
        phase = 2 * np.pi * (f_start_hz * t + 0.5 * (f_end_hz - f_start_hz) * t * t / sweep_s)
    elif law == "log":
        k = f_end_hz / f_start_hz
        if abs(k - 1.0) < 1e-12:
            phase = 2 * np.pi * f_start_hz * t
        else:
            phase = 2 * np.pi * f_start_hz * sweep_s / math.log(k) * (k ** (t / sweep_s) - 1.0)
    else:
        raise ValueError(f"law = {law!r}: allowed 'linear' or 'log'")
    pos = amplitude * np.sin(phase) * _taper(t.size, dt, taper_s)
    return _table(pos, dt)


def random_table(
    rms: float, band_hz: tuple[float, float], length_s: float, seed: int, taper_s: float = 0.5
) -> np.ndarray:
    """Gaussian motion with a flat spectrum inside ``band_hz`` and nothing outside, scaled to
    ``rms`` over the untapered part; reproducible from ``seed`` (numpy PCG64)."""
    dt = TABLE_DT / _FINE
    n = int(round(length_s / dt)) + 1
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(n, dt)
    spec = rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)
    spec[(f < band_hz[0]) | (f > band_hz[1])] = 0.0
    pos = np.fft.irfft(spec, n)
    scale = float(np.std(pos))
    if scale == 0.0:
        raise ValueError(f"band {band_hz} Hz holds no frequency of a {length_s} s record")
    pos *= rms / scale
    pos *= _taper(n, dt, taper_s)
    return _table(pos - pos[0], dt)


def recorded_table(
    time_s: np.ndarray, value: np.ndarray, lowpass_hz: float | None, taper_s: float = 0.5
) -> np.ndarray:
    """A recorded trajectory (strictly increasing times, any spacing) resampled by a cubic
    spline, optionally low-pass filtered (zero-phase Butterworth, 4th order) before it is
    differentiated, taken relative to its first sample and tapered at both ends."""
    from scipy.interpolate import CubicSpline  # here: 0.6 s of imports a sine profile skips
    from scipy.signal import butter, sosfiltfilt

    dt = TABLE_DT / _FINE
    t = np.arange(int(math.floor((time_s[-1] - time_s[0]) / dt)) + 1) * dt
    pos = CubicSpline(time_s - time_s[0], value)(t)
    if lowpass_hz is not None and len(pos) > 30:
        sos = butter(4, lowpass_hz, fs=1.0 / dt, output="sos")
        pos = sosfiltfilt(sos, pos)
    pos = (pos - pos[0]) * _taper(len(pos), dt, taper_s)
    return _table(pos, dt)

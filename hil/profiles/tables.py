"""Tabulated base motion (pure, no I/O): positions on a 4x finer grid than
:data:`hil.profiles.profile.TABLE_DT`, differentiated there by central differences (second order:
relative error (w h)^2 / 6 ~ 3e-5 at 10 Hz), then subsampled; raised-cosine tapers so that rate
and acceleration start and end at zero (the platform is never asked for a step in velocity)."""

from __future__ import annotations

import numpy as np

from hil import portable_math as pm
from hil.profiles.profile import TABLE_DT

FINE = 4
"""Positions are built on a grid this much finer than TABLE_DT."""
FINE_DT = TABLE_DT / FINE


def taper(n: int, dt: float, taper_s: float) -> np.ndarray:
    """Raised-cosine ramps of ``taper_s`` at both ends of ``n`` samples ``dt`` apart."""
    w = np.ones(n)
    m = min(int(round(taper_s / dt)), n // 2)
    if m > 0:
        ramp = 0.5 - 0.5 * pm.cos(np.pi * np.arange(m) / m)
        w[:m] = ramp
        w[n - m :] = ramp[::-1]
    return w


def table(pos_fine: np.ndarray) -> np.ndarray:
    """(3, N) value, rate, acceleration every TABLE_DT from positions every FINE_DT."""
    vel = np.gradient(pos_fine, FINE_DT)
    acc = np.gradient(vel, FINE_DT)
    return np.stack([pos_fine, vel, acc])[:, ::FINE].copy()

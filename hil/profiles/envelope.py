"""Motion-platform envelope check of a disturbance profile (Table 4.1), before anything moves.

The profile's peaks per DOF (displacement range, rate, acceleration) are found by sampling its
base motion, and compared with the rig file's ``[platform]`` limits. A profile that exceeds
them gets a report naming each limit and the peak reached; a run needs an explicit override.
The thesis's own Table 3.1 exceeds Table 4.1's accelerations (1 Hz at 9.5 deg p-p reaches
187 deg/s^2 against 140), so the report matters for the thesis's experiments themselves.
"""

from __future__ import annotations

import numpy as np

from hil.profiles.profile import MOTIONS, Profile
from hil.errors import EnvelopeExceeded

__all__ = ["EnvelopeExceeded", "check_envelope", "profile_peaks"]
from hil.units import DEG


def profile_peaks(profile: Profile, duration_s: float | None = None) -> dict:
    """{motion: (min, max, peak |rate|, peak |acceleration|)} in deg or m units.

    Sines are sampled densely over two periods of the slowest component (or ``duration_s``);
    the tabulated kinds (chirp, random, recorded) are read from their table.
    """
    out = {}
    comps = profile.sines()
    if comps:
        f_min = min(c.frequency_hz for c in comps)
        f_max = max(c.frequency_hz for c in comps)
        span = duration_s or max(2.0 / f_min, 1.0)
        n = int(min(2e6, max(20000, span * f_max * 400)))
        t = np.linspace(0.0, span, n)
        base = profile.base_arrays()
        for dof, motion in enumerate(MOTIONS):
            if not any(c.motion == motion for c in comps):
                continue
            a, w, ph = base.amp[dof], base.omega[dof], base.phase[dof]
            arg = np.outer(t, w) + ph
            pos = (a * (np.sin(arg) - np.sin(ph))).sum(axis=1)
            vel = (a * w * np.cos(arg)).sum(axis=1)
            acc = (-a * w * w * np.sin(arg)).sum(axis=1)
            out[motion] = _peaks(pos, vel, acc, dof)
    for motion, (pos, vel, acc) in profile.tables().items():
        out[motion] = _peaks(pos, vel, acc, MOTIONS.index(motion))
    return out


def _peaks(pos, vel, acc, dof: int) -> tuple[float, float, float, float]:
    scale = 1.0 / DEG if dof < 3 else 1.0
    return (
        float(pos.min()) * scale,
        float(pos.max()) * scale,
        float(np.abs(vel).max()) * scale,
        float(np.abs(acc).max()) * scale,
    )


def check_envelope(profile: Profile, platform) -> list[str]:
    """Violations of the rig file's [platform] limits (empty list: inside the envelope)."""
    if platform is None:
        return []
    violations = []
    for motion, (lo, hi, vel, acc) in profile_peaks(profile).items():
        lim = getattr(platform, motion)
        unit = "deg" if motion in MOTIONS[:3] else "m"
        p_lo, p_hi = lim.position
        if lo < p_lo - 1e-9 or hi > p_hi + 1e-9:
            violations.append(
                f"{motion} position {lo:.3g}..{hi:.3g} {unit} beyond "
                f"{p_lo:g}..{p_hi:g} {unit} (platform.{motion}.position)"
            )
        if vel > lim.velocity * (1 + 1e-9):
            violations.append(
                f"{motion} rate peak {vel:.4g} {unit}/s beyond +-{lim.velocity:g} "
                f"{unit}/s (platform.{motion}.velocity)"
            )
        if acc > lim.acceleration * (1 + 1e-9):
            violations.append(
                f"{motion} acceleration peak {acc:.4g} {unit}/s^2 beyond "
                f"+-{lim.acceleration:g} {unit}/s^2 (platform.{motion}.acceleration)"
            )
    return violations

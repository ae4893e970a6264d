"""Unit conversions at the edges: the one place where degrees, volts, counts and g meet SI.

Inside the package everything is rad, rad/s, rad/s^2, N m, m/s^2 and s. Files and raw hardware
signals use the thesis's units (degrees, deg/s, (deg/s)^2, volts, encoder counts); they are
converted here and nowhere else.
"""

from __future__ import annotations

import math

DEG = math.pi / 180.0
"""One degree in radians."""

STANDARD_GRAVITY = 9.80665
"""m/s^2 per g."""

TWO_PI = 2.0 * math.pi


def deg_to_rad(value_deg: float) -> float:
    return value_deg * DEG


def deg2_to_rad2(variance_deg2: float) -> float:
    """A variance in (deg/s)^2, (deg/s^2)^2 or (deg/s^3)^2 to the same in rad units."""
    return variance_deg2 * DEG * DEG


def rad2_to_deg2(variance_rad2: float) -> float:
    """A variance in rad^2 (or (rad/s)^2, (rad/s^2)^2) to deg^2: the thesis's units."""
    return variance_rad2 / (DEG * DEG)


def g_to_mps2(value_g: float) -> float:
    return value_g * STANDARD_GRAVITY


def rad_per_count(counts_per_rev: int) -> float:
    """Encoder resolution: radians per count."""
    return TWO_PI / counts_per_rev


def rad_to_counts(angle_rad: float, counts_per_rev: int) -> int:
    """Relative angle to the integer count an incremental encoder reports (floor quantization)."""
    return math.floor(angle_rad * counts_per_rev / TWO_PI)


def counts_to_rad(counts: float, counts_per_rev: int) -> float:
    return counts * TWO_PI / counts_per_rev


def volts_to_torque(volts: float, gain_nm_per_v: float) -> float:
    return volts * gain_nm_per_v


def torque_to_volts(torque_nm: float, gain_nm_per_v: float) -> float:
    return torque_nm / gain_nm_per_v


def rad_to_urad(value_rad: float) -> float:
    return value_rad * 1e6

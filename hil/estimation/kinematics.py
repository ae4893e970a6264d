"""Kinematics of the accelerometer array (pure, no I/O): eq. 2.10 and its least-squares inverse.

The gimbal's own kinematic chain (base yaw-pitch-roll, azimuth, elevation) lives with the plant
in :mod:`hil.plant.dynamics`.
"""

from __future__ import annotations

import math

import numpy as np

from hil.config.array_geometry import channel_lines, checked_design
from hil.config.rigfile import AccelerometersSpec
from hil.portable_linalg import pinv


def specific_force(w: tuple, a: tuple, f0: tuple, r: tuple) -> tuple[float, float, float]:
    """Eq. 2.10 with gravity: f_P = f_O + alpha x r + omega x (omega x r), in body axes.

    The reference form of what :func:`hil.plant.dynamics.read_sensors` computes per channel.

    Parameters
    ----------
    w : tuple of 3 floats
        Angular rate omega of the body, rad/s.
    a : tuple of 3 floats
        Angular acceleration alpha, rad/s^2.
    f0 : tuple of 3 floats
        Specific force at the reference point O, m/s^2.
    r : tuple of 3 floats
        Position of the point P from O, m.

    Returns
    -------
    tuple of 3 floats
        Specific force at P, m/s^2.
    """
    wx, wy, wz = w
    ax, ay, az = a
    rx, ry, rz = r
    # omega x r
    cx, cy, cz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
    return (
        f0[0] + (ay * rz - az * ry) + (wy * cz - wz * cy),
        f0[1] + (az * rx - ax * rz) + (wz * cx - wx * cz),
        f0[2] + (ax * ry - ay * rx) + (wx * cy - wy * cx),
    )


class AccelerometerArray:
    """Angular acceleration from an array of triaxial accelerometers (eq. 2.13, least squares).

    Any number >= 4 of sensors with any positions and orientations whose channels determine
    the 12 unknowns of eq. 2.13 (:data:`hil.config.array_geometry.UNKNOWNS`). The least-squares
    solution is one fixed linear map, so ``solve`` is a 3 x N matrix product on the channel
    accelerations (m/s^2);
    for the thesis placement it equals eqs. 2.44-2.46 divided by r (:meth:`thesis`).
    ``affects[i]`` lists the channels that enter axis i of the solution (for validity, 5.2).
    """

    def __init__(self, positions: list, directions: list) -> None:
        D = checked_design(positions, directions)
        self.design = D
        self.pinv = pinv(D)  # machine-independent bits (hil.portable_linalg), not LAPACK's
        self.matrix = np.ascontiguousarray(self.pinv[3:6])
        self.quadratic = np.ascontiguousarray(self.pinv[6:12])
        self.affects = [
            tuple(np.nonzero(np.abs(self.matrix[i]) > 1e-12 * np.abs(self.matrix).max())[0])
            for i in range(3)
        ]

    @classmethod
    def from_spec(cls, spec: AccelerometersSpec) -> AccelerometerArray:
        return cls(*channel_lines(spec))

    def solve(self, accel_mps2: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Angular acceleration (rad/s^2, elevation-body axes) into ``out`` (length 3)."""
        return np.dot(self.matrix, accel_mps2, out=out)

    def rate_magnitudes(self, accel_mps2: np.ndarray) -> np.ndarray:
        """|wx|, |wy|, |wz| from eqs. 2.47-2.49 (a = wy wz, b = wx wz, c = wx wy); NaN where a
        product is too small to divide by. A cross-check against the gyros, sign-ambiguous."""
        s = self.quadratic @ accel_mps2
        a, b, c = s[5], s[4], s[3]
        out = np.full(3, np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            for i, (num, den) in enumerate(((b * c, a), (a * c, b), (a * b, c))):
                if abs(den) > 1e-12 and num / den >= 0:
                    out[i] = math.sqrt(num / den)
        return out

    @staticmethod
    def thesis(arm_m: float, index: dict[tuple[str, str], int], n_channels: int = 12) -> np.ndarray:
        """The 3 x N matrix of eqs. 2.44-2.46 divided by r, for the thesis placement."""
        m = np.zeros((3, n_channels))
        k = 0.5 / arm_m

        def add(row: int, role: str, axis: str, sign: float) -> None:
            m[row, index[(role, axis)]] += sign * k

        terms = (
            # eq. 2.44: wx' = (aP2z - aOz - aP3y + aOy) / 2r
            (0, "y", "z", 1), (0, "O", "z", -1), (0, "z", "y", -1), (0, "O", "y", 1),
            # eq. 2.45: wy' = (aP3x - aOx - aP1z + aOz) / 2r
            (1, "z", "x", 1), (1, "O", "x", -1), (1, "x", "z", -1), (1, "O", "z", 1),
            # eq. 2.46: wz' = (aP1y - aOy - aP2x + aOx) / 2r
            (2, "x", "y", 1), (2, "O", "y", -1), (2, "y", "x", -1), (2, "O", "x", 1),
        )  # fmt: skip
        for row, role, axis, sign in terms:
            add(row, role, axis, sign)
        return m


def array_noise_gain(spec: AccelerometersSpec) -> float:
    """The array's angular-acceleration variance (rad/s^2)^2 per channel variance (m/s^2)^2:
    the mean squared row of the solution matrix (eqs. 2.44-2.46).

    Parameters
    ----------
    spec : AccelerometersSpec
        The rig file's accelerometer array.

    Returns
    -------
    float
        The gain, 1/m^2.
    """
    m = AccelerometerArray.from_spec(spec).matrix
    return float(np.sum(m**2, axis=1).mean())

"""Rigid-body kinematics of the gimbal and its accelerometer array (pure, no I/O).

Frames: earth e (z up), base b = e * Rz(yaw) Ry(pitch) Rx(roll) (thesis 2.2, yaw-pitch-roll),
azimuth body A = b * Rz(eta), elevation body E = A * Ry(eps). The inertial sensors sit on E.
"""

from __future__ import annotations

import math

import numpy as np


def base_rates(e9: list[float], out: list[float]) -> None:
    """Base angular velocity and acceleration in base axes from yaw-pitch-roll and derivatives.

    ``e9`` = [psi, theta, phi, psi', theta', phi', psi'', theta'', phi'']; ``out`` gets
    [p, q, r, p', q', r'] (body-axis components; their derivative is the inertial angular
    acceleration expressed in base axes).
    """
    _, th, ph, dps, dth, dph, ddps, ddth, ddph = e9
    sth, cth = math.sin(th), math.cos(th)
    sph, cph = math.sin(ph), math.cos(ph)
    out[0] = dph - dps * sth
    out[1] = dth * cph + dps * cth * sph
    out[2] = -dth * sph + dps * cth * cph
    out[3] = ddph - ddps * sth - dps * dth * cth
    out[4] = (ddth * cph - dth * dph * sph + ddps * cth * sph - dps * dth * sth * sph
              + dps * dph * cth * cph)
    out[5] = (-ddth * sph - dth * dph * cph + ddps * cth * cph - dps * dth * sth * cph
              - dps * dph * cth * sph)


def azimuth_carrier(wb: list[float]) -> tuple[float, float]:
    """Inertial rate and acceleration of the base about the azimuth axis (eq. 2.92's psi terms)."""
    return wb[2], wb[5]


def elevation_carrier(wb: list[float], eta: float, deta: float) -> tuple[float, float]:
    """Inertial rate and acceleration of the azimuth body about the elevation axis (eq. 2.98)."""
    s, c = math.sin(eta), math.cos(eta)
    wx = c * wb[0] + s * wb[1]
    wy = -s * wb[0] + c * wb[1]
    ay = -s * wb[3] + c * wb[4] - deta * wx
    return wy, ay


def elevation_body_motion(e9: list[float], wb: list[float], eta: float, deta: float, ddeta: float,
                          eps: float, deps: float, ddeps: float, g: float,
                          out: list[float]) -> None:
    """Angular velocity, angular acceleration and gravity specific force of the elevation body.

    ``out`` gets [wx, wy, wz, ax, ay, az, fgx, fgy, fgz] in elevation-body axes; f_g is what an
    accelerometer at rest reads from gravity, R^T (0, 0, +g).
    """
    # azimuth body: w_A = Rz^T w_b + eta' e_z ; a_A = Rz^T a_b + (Rz^T w_b) x (eta' e_z) + eta'' e_z
    se, ce = math.sin(eta), math.cos(eta)
    ux = ce * wb[0] + se * wb[1]
    uy = -se * wb[0] + ce * wb[1]
    uz = wb[2]
    wAx, wAy, wAz = ux, uy, uz + deta
    aAx = ce * wb[3] + se * wb[4] + uy * deta
    aAy = -se * wb[3] + ce * wb[4] - ux * deta
    aAz = wb[5] + ddeta
    # elevation body: w_E = Ry^T w_A + eps' e_y ; a_E = Ry^T a_A + (Ry^T w_A) x (eps' e_y) + eps'' e_y
    sp, cp = math.sin(eps), math.cos(eps)
    vx = cp * wAx - sp * wAz
    vy = wAy
    vz = sp * wAx + cp * wAz
    out[0] = vx
    out[1] = vy + deps
    out[2] = vz
    out[3] = cp * aAx - sp * aAz - vz * deps
    out[4] = aAy + ddeps
    out[5] = sp * aAx + cp * aAz + vx * deps
    # gravity: earth z expressed in E = Ry^T Rz^T Rx^T Ry^T Rz^T e_z (yaw does not matter)
    th, ph = e9[1], e9[2]
    sth, cth, sph, cph = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    bx, by, bz = -sth, cth * sph, cth * cph  # e_z in base axes
    ax_, ay_ = ce * bx + se * by, -se * bx + ce * by  # in azimuth axes
    out[6] = g * (cp * ax_ - sp * bz)
    out[7] = g * ay_
    out[8] = g * (sp * ax_ + cp * bz)


def specific_force(w: tuple, a: tuple, f0: tuple, r: tuple) -> tuple[float, float, float]:
    """Eq. 2.10 with gravity: f_P = f_O + alpha x r + omega x (omega x r), in body axes."""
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


class ArrayGeometryError(ValueError):
    """An accelerometer array whose channels do not determine the angular acceleration."""


UNKNOWNS = ("a0x", "a0y", "a0z", "alpha_x", "alpha_y", "alpha_z",
            "s_xx", "s_yy", "s_zz", "s_xy", "s_xz", "s_yz")
"""Unknowns of eq. 2.13 per array sample: specific force at the body origin, angular
acceleration, and the symmetric W^2 = w w' - |w|^2 I (so s_xy = wx wy, s_xz = wx wz, ...)."""


def design_matrix(positions: list, directions: list) -> np.ndarray:
    """Rows of eq. 2.13 per channel: f = u.a0 + u.(alpha x r) + u.(W^2 r), linear in UNKNOWNS."""
    rows = []
    for r, u in zip(positions, directions):
        rx, ry, rz = r
        ux, uy, uz = u
        rows.append([
            ux, uy, uz,
            ry * uz - rz * uy, rz * ux - rx * uz, rx * uy - ry * ux,  # u.(alpha x r) = alpha.(r x u)
            ux * rx, uy * ry, uz * rz,
            ux * ry + uy * rx, ux * rz + uz * rx, uy * rz + uz * ry,
        ])
    return np.array(rows, dtype=float)


class AccelerometerArray:
    """Angular acceleration from an array of triaxial accelerometers (eq. 2.13, least squares).

    Any number >= 4 of sensors with any positions and orientations whose channels determine
    the 12 unknowns of eq. 2.13 (:data:`UNKNOWNS`). The least-squares solution is one fixed
    linear map, so ``solve`` is a 3 x N matrix product on the channel accelerations (m/s^2);
    for the thesis placement it equals eqs. 2.44-2.46 divided by r (:meth:`thesis`).
    ``affects[i]`` lists the channels that enter axis i of the solution (for validity, 5.2).
    """

    def __init__(self, positions: list, directions: list) -> None:
        D = design_matrix(positions, directions)
        if D.shape[0] < len(UNKNOWNS):
            raise ArrayGeometryError(
                f"{D.shape[0]} channels cannot determine the {len(UNKNOWNS)} unknowns of eq. 2.13")
        sv = np.linalg.svd(D, compute_uv=False)
        if sv[-1] < 1e-9 * sv[0]:
            raise ArrayGeometryError(
                "the accelerometer positions and directions do not determine the angular "
                "acceleration (eq. 2.13 is rank deficient): use non-coplanar sensors")
        self.design = D
        self.pinv = np.linalg.pinv(D)
        self.matrix = np.ascontiguousarray(self.pinv[3:6])
        self.quadratic = np.ascontiguousarray(self.pinv[6:12])
        self.affects = [tuple(np.nonzero(np.abs(self.matrix[i]) > 1e-12 * np.abs(self.matrix).max())[0])
                        for i in range(3)]

    @classmethod
    def from_spec(cls, spec) -> AccelerometerArray:
        sensors = {s.name: s for s in spec.sensors}
        positions = [tuple(sensors[c.sensor].position_m) for c in spec.channels]
        directions = [sensors[c.sensor].direction(c.axis) for c in spec.channels]
        return cls(positions, directions)

    def solve(self, accel_mps2: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Angular acceleration (rad/s^2, elevation-body axes) into ``out`` (length 3)."""
        return np.dot(self.matrix, accel_mps2, out=out)

    def solve_all(self, accel_mps2: np.ndarray) -> np.ndarray:
        """All 12 unknowns of eq. 2.13 (see :data:`UNKNOWNS`)."""
        return self.pinv @ accel_mps2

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

        # eq. 2.44: wx' = (aP2z - aOz - aP3y + aOy) / 2r
        add(0, "y", "z", 1), add(0, "O", "z", -1), add(0, "z", "y", -1), add(0, "O", "y", 1)
        # eq. 2.45: wy' = (aP3x - aOx - aP1z + aOz) / 2r
        add(1, "z", "x", 1), add(1, "O", "x", -1), add(1, "x", "z", -1), add(1, "O", "z", 1)
        # eq. 2.46: wz' = (aP1y - aOy - aP2x + aOx) / 2r
        add(2, "x", "y", 1), add(2, "O", "y", -1), add(2, "y", "x", -1), add(2, "O", "x", 1)
        return m

"""Whether an accelerometer array determines the angular acceleration (eq. 2.13): the rig
file's check of its geometry, and the design matrix the estimator inverts
(:class:`hil.estimation.kinematics.AccelerometerArray`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from hil.config.rigfile import AccelerometersSpec


class ArrayGeometryError(ValueError):
    """An accelerometer array whose channels do not determine the angular acceleration."""


UNKNOWNS = (
    "a0x",
    "a0y",
    "a0z",
    "alpha_x",
    "alpha_y",
    "alpha_z",
    "s_xx",
    "s_yy",
    "s_zz",
    "s_xy",
    "s_xz",
    "s_yz",
)
"""Unknowns of eq. 2.13 per array sample: specific force at the body origin, angular
acceleration, and the symmetric W^2 = w w' - |w|^2 I (so s_xy = wx wy, s_xz = wx wz, ...)."""


def design_matrix(positions: list, directions: list) -> np.ndarray:
    """Rows of eq. 2.13 per channel: f = u.a0 + u.(alpha x r) + u.(W^2 r), linear in UNKNOWNS.

    Parameters
    ----------
    positions : list of 3-vectors
        Each channel's accelerometer position in body axes, m.
    directions : list of 3-vectors
        Each channel's unit sensing direction.

    Returns
    -------
    ndarray, shape (channels, len(UNKNOWNS))
        The matrix whose least-squares inverse gives the array's unknowns (eq. 2.14).
    """
    rows = []
    for r, u in zip(positions, directions):
        rx, ry, rz = r
        ux, uy, uz = u
        rows.append(
            [
                ux,
                uy,
                uz,
                ry * uz - rz * uy,
                rz * ux - rx * uz,
                rx * uy - ry * ux,  # u.(alpha x r) = alpha.(r x u)
                ux * rx,
                uy * ry,
                uz * rz,
                ux * ry + uy * rx,
                ux * rz + uz * rx,
                uy * rz + uz * ry,
            ]
        )
    return np.array(rows, dtype=float)


def checked_design(positions: list, directions: list) -> np.ndarray:
    """The design matrix of eq. 2.13, or :class:`ArrayGeometryError` saying why the channels
    cannot determine its unknowns (too few, or coplanar: rank deficient)."""
    D = design_matrix(positions, directions)
    if D.shape[0] < len(UNKNOWNS):
        raise ArrayGeometryError(
            f"{D.shape[0]} channels cannot determine the {len(UNKNOWNS)} unknowns of eq. 2.13"
        )
    sv = np.linalg.svd(D, compute_uv=False)
    if sv[-1] < 1e-9 * sv[0]:
        raise ArrayGeometryError(
            "the accelerometer positions and directions do not determine the angular "
            "acceleration (eq. 2.13 is rank deficient): use non-coplanar sensors"
        )
    return D


def channel_lines(spec: AccelerometersSpec) -> tuple[list, list]:
    """Each channel's sensor position (m) and unit sensing direction, in body axes."""
    sensors = {s.name: s for s in spec.sensors}
    positions = [tuple(sensors[c.sensor].position_m) for c in spec.channels]
    directions = [sensors[c.sensor].direction(c.axis) for c in spec.channels]
    return positions, directions

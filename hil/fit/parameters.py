"""The software plant's fitted parameters: what each one is, where it lives in a rig file.

A parameter is read from and written into a rig file's data (the dict ``tomllib`` gives), in SI.
Derived ones map onto the fields the plant reads: the inertia about an axis onto one entry of a
gimbal's tensor (the rest of the tensor is the CAD's), a structural mode's frequency and damping
ratio onto its spring and damper through the two-mass split the rig file gives (3.3.6), the
elevation's unbalance onto its centre of gravity's height (Fig 3.5).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Data = dict


def _az_split(d: Data) -> tuple[float, float]:
    """(motor side, load side) inertia of the azimuth's compliance about its axis (3.3.6): the
    motor side is ``motor_side_fraction`` of the outer gimbal, the load side the rest with the
    elevation (at zero elevation)."""
    az, el = d["plant"]["azimuth"], d["plant"]["elevation"]
    j_o, j_i = az["inertia_kgm2"][2][2], el["inertia_kgm2"][2][2]
    f = az.get("motor_side_fraction", 0.4)
    return f * j_o, (1 - f) * j_o + j_i


def _el_split(d: Data) -> tuple[float, float]:
    """(elevation body, appendage) inertia of the elevation's compliance about its axis."""
    el = d["plant"]["elevation"]
    j = el["inertia_kgm2"][1][1]
    f = el.get("appendage_fraction", 0.1)
    return (1 - f) * j, f * j


def _split(d: Data, axis: str) -> tuple[float, float]:
    return _az_split(d) if axis == "az" else _el_split(d)


def _body(d: Data, axis: str) -> dict:
    return d["plant"]["azimuth" if axis == "az" else "elevation"]


def _mode_hz(d: Data, axis: str) -> float:
    """The two-mass natural frequency sqrt(k (J1 + J2) / (J1 J2)) / 2 pi (3.3.6)."""
    j1, j2 = _split(d, axis)
    k = _body(d, axis)["stiffness_nm_per_rad"]
    return math.sqrt(k * (j1 + j2) / (j1 * j2)) / (2 * math.pi)


def _mode_zeta(d: Data, axis: str) -> float:
    """The mode's damping ratio c / (2 sqrt(k mu)), mu = J1 J2 / (J1 + J2)."""
    j1, j2 = _split(d, axis)
    mu = j1 * j2 / (j1 + j2)
    b = _body(d, axis)
    return b["damping_nms_per_rad"] / (2 * math.sqrt(b["stiffness_nm_per_rad"] * mu))


def _set_mode(d: Data, axis: str, hz: float, zeta: float) -> None:
    j1, j2 = _split(d, axis)
    mu = j1 * j2 / (j1 + j2)
    k = (2 * math.pi * hz) ** 2 * mu
    b = _body(d, axis)
    b["stiffness_nm_per_rad"] = k
    b["damping_nms_per_rad"] = 2 * zeta * math.sqrt(k * mu)


def _inertia(d: Data, axis: str) -> float:
    """About the axis: the azimuth's zz of both gimbals (their COGs on the axis), the
    elevation's yy about its COG plus m d^2 of the COG's offset from the axis."""
    el = d["plant"]["elevation"]
    if axis == "az":
        return d["plant"]["azimuth"]["inertia_kgm2"][2][2] + el["inertia_kgm2"][2][2]
    cx, _, cz = el["cog_m"]
    return el["inertia_kgm2"][1][1] + el["mass_kg"] * (cx * cx + cz * cz)


def _set_inertia(d: Data, axis: str, value: float) -> None:
    """Sets the one tensor entry (a mode keeps its frequency and damping ratio) and the axis's
    ``inertia_kgm2``, the figure the controllers are designed with."""
    hz, zeta = _mode_hz(d, axis), _mode_zeta(d, axis)
    el = d["plant"]["elevation"]
    if axis == "az":
        d["plant"]["azimuth"]["inertia_kgm2"][2][2] = value - el["inertia_kgm2"][2][2]
    else:
        cx, _, cz = el["cog_m"]
        el["inertia_kgm2"][1][1] = value - el["mass_kg"] * (cx * cx + cz * cz)
    d["axes"][axis]["inertia_kgm2"] = value
    _set_mode(d, axis, hz, zeta)


@dataclass(frozen=True)
class FitParameter:
    """One parameter: ``name`` (``az.inertia``), its unit for people (``scale`` SI -> unit),
    what it is, and how it is read from and written into rig-file data (SI)."""

    name: str
    unit: str
    scale: float
    what: str
    get: Callable[[Data], float]
    put: Callable[[Data, float], None]
    lower: float = 0.0  # SI bounds of the search
    upper: float = math.inf


def _axis_params(axis: str) -> list[FitParameter]:
    ax = lambda d: d["axes"][axis]  # noqa: E731
    out = [
        FitParameter(
            f"{axis}.inertia",
            "kg m^2",
            1.0,
            "inertia about the axis",
            lambda d: _inertia(d, axis),
            lambda d, v: _set_inertia(d, axis, v),
            1e-5,
            100.0,
        ),
        FitParameter(
            f"{axis}.coulomb",
            "N m",
            1.0,
            "Coulomb friction of the bearing",
            lambda d: ax(d)["coulomb_friction_nm"],
            lambda d, v: _set_coulomb(d, axis, v),
            0.0,
            100.0,
        ),
    ]
    out += [
        FitParameter(
            f"{axis}.stiction",
            "N m",
            1.0,
            "break-away torque of the bearing (>= Coulomb)",
            lambda d: ax(d)["stiction_nm"],
            lambda d, v: _set_stiction(d, axis, v),
            0.0,
            100.0,
        ),
        FitParameter(
            f"{axis}.viscous",
            "N m s/rad",
            1.0,
            "viscous friction of the bearing",
            lambda d: ax(d).get("viscous_friction_nms_per_rad", 0.0),
            lambda d, v: ax(d).__setitem__("viscous_friction_nms_per_rad", v),
            0.0,
            1000.0,
        ),
        FitParameter(
            f"{axis}.mode_hz",
            "Hz",
            1.0,
            "structural mode's natural frequency (3.3.6)",
            lambda d: _mode_hz(d, axis),
            lambda d, v: _set_mode(d, axis, v, _mode_zeta(d, axis)),
            5.0,
            2000.0,
        ),
        FitParameter(
            f"{axis}.mode_damping",
            "",
            1.0,
            "structural mode's damping ratio",
            lambda d: _mode_zeta(d, axis),
            lambda d, v: _set_mode(d, axis, _mode_hz(d, axis), v),
            1e-3,
            2.0,
        ),
    ]
    if axis == "el":
        out.append(
            FitParameter(
                "el.unbalance",
                "mm",
                1e3,
                "height of the elevation's COG over its axis (Fig 3.5)",
                lambda d: d["plant"]["elevation"]["cog_m"][2],
                _set_unbalance,
                -0.1,
                0.1,
            )
        )
    return out  # fmt: skip


def _set_coulomb(d: Data, axis: str, v: float) -> None:
    a = d["axes"][axis]
    a["coulomb_friction_nm"] = v
    a["stiction_nm"] = max(a["stiction_nm"], v)


def _set_stiction(d: Data, axis: str, v: float) -> None:
    a = d["axes"][axis]
    a["stiction_nm"] = max(v, a["coulomb_friction_nm"])


def _set_unbalance(d: Data, v: float) -> None:
    """The COG's height; the inertia about the axis is kept (the tensor about the COG moves)."""
    j = _inertia(d, "el")
    d["plant"]["elevation"]["cog_m"][2] = v
    _set_inertia(d, "el", j)


def _plant(key: str) -> tuple[Callable, Callable]:
    return (lambda d: d["plant"][key]), (lambda d, v: d["plant"].__setitem__(key, v))


PARAMETERS: tuple[FitParameter, ...] = (
    *_axis_params("az"),
    *_axis_params("el"),
    FitParameter("gyro_delay", "ms", 1e3, "command to gyro reading transport delay",
                 *_plant("gyro_delay_s"), 0.0, 0.01),
    FitParameter("accel_delay", "ms", 1e3, "command to accelerometer reading transport delay",
                 *_plant("accel_delay_s"), 0.0, 0.01),
    FitParameter("gyro_noise", "(deg/s)^2", 1.0, "gyro noise variance per sample",
                 *_plant("gyro_noise_var_dps2"), 0.0, 100.0),
    FitParameter("array_noise", "(deg/s^2)^2", 1.0, "array angular-acceleration noise variance",
                 *_plant("array_noise_var_dps2"), 0.0, 1e6),
)  # fmt: skip
BY_NAME = {p.name: p for p in PARAMETERS}
ORDER = {p.name: i for i, p in enumerate(PARAMETERS)}
"""Values are written in this order: an inertia before its mode (the mode's spring follows the
inertia), the unbalance after the elevation's inertia."""


def read_values(data: Data, names: list[str] | tuple[str, ...]) -> np.ndarray:
    return np.array([BY_NAME[n].get(data) for n in names], dtype=float)


def write_values(data: Data, values: dict[str, float]) -> None:
    """Set the parameters into ``data`` (in place), in :data:`ORDER`; a set of stiction and
    Coulomb together leaves stiction >= Coulomb."""
    stiction = {}
    for name in sorted(values, key=ORDER.__getitem__):
        if name.endswith(".stiction"):
            stiction[name] = values[name]
            continue
        BY_NAME[name].put(data, float(values[name]))
    for name, v in stiction.items():
        BY_NAME[name].put(data, float(v))

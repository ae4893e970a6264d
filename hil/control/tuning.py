"""Auto-tuning (`hil design --tune`): the most aggressive gains that keep the target margins.

Each controller has one design knob searched here, everything else fixed by the rig file:
the standard controller's design frequency f_c (kp = J w_c, ki = kp w_c/2.5, kv = kp (w_c/4)^2,
the rule of tools/tune_standard.py), the acceleration loop's electronic inertia ratio, the
SDF-LQR's bandwidth (its integral weight), the disturbance observer's Q-filter frequency. The
load torque estimator has no gain of its own (the thesis keeps the standard gains). Margins and
stability come from :mod:`hil.control.loop_model`; the search is a bisection on the knob (margins fall
as it rises), and the result can be written into a rig file with its comments kept (tomlkit).
"""

from __future__ import annotations

import math
from pathlib import Path

import tomlkit

from hil.control.design import CONTROLLER_TABLES, missing_table
from hil.control.loop_model import analyze

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


def _meets(name: str, axis: str, spec: RigFile, pm: float, gm: float, gains=None) -> bool:
    a = analyze(name, axis, spec, gains)
    return a.stable and a.phase_margin_deg >= pm and a.gain_margin_db >= gm


def _bisect(ok, lo: float, hi: float, steps: int = 14) -> float | None:
    """Largest x in [lo, hi] with ok(x), assuming ok holds below some threshold."""
    if not ok(lo):
        return None
    if ok(hi):
        return hi
    for _ in range(steps):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def standard_gains(inertia: float, fc: float, ri: float = 2.5, rv: float = 4.0) -> dict:
    """The standard controller's design rule: kp = J w_c, ki = kp w_c / ri, kv = kp (w_c / rv)^2.

    Parameters
    ----------
    inertia : float
        Axis inertia J, kg m^2.
    fc : float
        Design (crossover) frequency, Hz; w_c = 2 pi fc.
    ri, rv : float, optional
        Ratios of w_c to the integral and double-integral zeros (2.5 and 4 by default).

    Returns
    -------
    dict
        ``kp`` (N m s/rad), ``ki`` (N m/rad), ``kv`` (N m/(rad s)).
    """
    wc = 2 * math.pi * fc
    kp = inertia * wc
    return {"kp": kp, "ki": kp * wc / ri, "kv": kp * (wc / rv) ** 2}


def with_values(spec: RigFile, table: str, axis: str, **values):
    """The spec with ``[controllers.<table>.<axis>]`` values replaced (a copy; spec is frozen).

    Parameters
    ----------
    spec : RigFile
        The validated rig file.
    table : str
        The controller table, e.g. ``standard`` or ``sdf_lqr``.
    axis : {'az', 'el'}
        The axis.
    **values
        Field names and their new values.

    Returns
    -------
    RigFile
        A validated copy.
    """
    c = spec.controllers
    current = getattr(c, table)
    new_axis = getattr(current, axis).model_copy(update=values)
    return spec.model_copy(
        update={
            "controllers": c.model_copy(update={table: current.model_copy(update={axis: new_axis})})
        }
    )


# each controller's design knob and its search range (sdf-lqr: set from the bandwidth below)
_KNOBS: dict[str, tuple[str, float, float]] = {  # (knob, low, high); sdf-lqr searches a bandwidth
    "accel-loop": ("inertia_ratio", 0.01, 3.0),
    "sdf-lqr": ("q_integral", 2.0, 150.0),
    "dob": ("q_filter_hz", 5.0, 400.0),
    "dob-ff": ("q_filter_hz", 5.0, 400.0),
}
TUNABLE = ("standard", *_KNOBS)
"""The controllers `hil design --tune` tunes by default (lte has no gain of its own)."""


def tune(
    spec: RigFile, axis: str, name: str, pm: float = 30.0, gm: float = 6.0
) -> tuple[dict, object]:
    """The most aggressive gains of one controller on one axis that meet the target margins.

    Bisects the controller's knob (the standard law's design frequency, the others' acceleration
    gain or bandwidth) with the loop model of :mod:`hil.control.loop_model`.

    Parameters
    ----------
    spec : RigFile
        The validated rig file.
    axis : {'az', 'el'}
        The axis.
    name : str
        A controller name.
    pm : float, optional
        Target phase margin, deg.
    gm : float, optional
        Target gain margin, dB.

    Returns
    -------
    values : dict
        The tuned knob (and, for the standard law, its gains).
    spec : RigFile
        The rig file with them.

    Raises
    ------
    ValueError
        When no value in the knob's range meets the margins, or the controller's table is missing.
    """
    J = getattr(spec.axes, axis).inertia_kgm2
    if name in ("standard", "lte"):

        def ok(fc):
            trial = with_values(spec, "standard", axis, **standard_gains(J, fc))
            return _meets(name, axis, trial, pm, gm)

        fc = _bisect(ok, 5.0, 150.0)
        if fc is None:
            raise ValueError(f"{axis} {name}: no design frequency meets PM {pm} / GM {gm}")
        values = standard_gains(J, fc)
        return {"design_hz": fc, **values}, with_values(spec, "standard", axis, **values)
    table = CONTROLLER_TABLES[name]
    knob, lo, hi = _KNOBS[name]
    why = missing_table(spec, name)
    if why:
        raise ValueError(f"{why} to tune")
    if name == "sdf-lqr":  # bandwidth of the Butterworth pattern, (q_int/(r J^2))^(1/6)
        r = getattr(spec.controllers.sdf_lqr, axis).r

        def q_of(hz):
            return (2 * math.pi * hz) ** 6 * J * J * r

        def ok_sdf(hz):
            return _meets(name, axis, with_values(spec, table, axis, q_integral=q_of(hz)), pm, gm)

        hz = _bisect(ok_sdf, 2.0, 150.0)
        if hz is None:
            raise ValueError(f"{axis} {name}: no bandwidth meets PM {pm} / GM {gm}")
        return (
            {"q_integral": q_of(hz), "bandwidth_hz": hz},
            with_values(spec, table, axis, q_integral=q_of(hz)),
        )

    def ok_knob(x):
        return _meets(name, axis, with_values(spec, table, axis, **{knob: x}), pm, gm)

    x = _bisect(ok_knob, lo, hi)
    if x is None:
        raise ValueError(f"{axis} {name}: no {knob} meets PM {pm} / GM {gm}")
    return {knob: x}, with_values(spec, table, axis, **{knob: x})


def write_rig(source_text: str, updates: list[tuple[str, str, dict]], path: Path) -> None:
    """Write the rig file with ``[controllers.<table>.<axis>]`` values replaced, comments kept.

    Parameters
    ----------
    source_text : str
        The rig file's TOML text.
    updates : list of (table, axis, values)
        The tables to change and their new values.
    path : Path
        Where to write it.
    """
    doc = tomlkit.parse(source_text)
    for table, axis, values in updates:
        t = doc["controllers"][table][axis]
        for k, v in values.items():
            if k in ("design_hz", "bandwidth_hz"):
                continue
            t[k] = float(f"{v:.6g}")
    Path(path).write_text(tomlkit.dumps(doc))

"""Auto-tuning (`hil design --tune`): the stiffest design within the target margins (3.4).

Each controller has a few design variables (:data:`KNOBS`), everything else fixed by the rig
file: the standard PII2's crossover and its two integral zeros (kp = J w_c, ki = kp w_c / ri,
kv = kp (w_c / rv)^2), the acceleration loop's electronic inertia, outer gain and inner integral,
the SDF-LQR's bandwidth (its integral weight) and electronic inertia, the disturbance observers'
Q-filter frequency and gain. The objective is the loop model's prediction of the Table 3.1
cells (stiffness over the band), the constraint the thesis's margins for the axis (+-3 deg /
+-1 dB, never outside +-6 / +-2) or given minimums. The load torque estimator has no gain of its
own (the thesis keeps the standard's, 3.4.2). The result can be written into a rig file with its
comments kept (tomlkit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np
import tomlkit

from hil.control.names import missing_table
from hil.thesis import THESIS_MARGINS

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


class NoDesignError(ValueError):
    """The search found no design within the margins (the rig file's gains stay)."""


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


TUNABLE = ("standard", "accel-loop", "sdf-lqr", "dob", "dob-ff", "sdf-ff")
"""The controllers `hil design --tune` tunes by default (lte has no gain of its own: the thesis
keeps the standard's, 3.4.2, so the standard's tuning holds the lte's margins too)."""

THESIS_TOLERANCES = ((3.0, 1.0), (6.0, 2.0))
"""Margin windows around the thesis's (deg, dB): the target, then the limit never to leave."""


@dataclass
class _Knobs:
    """One controller's design variables (searched in log space) and how they set its table."""

    names: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    start: Callable[[RigFile, str], list[float]]
    apply: Callable[[RigFile, str, dict], tuple[str, dict]]  # -> (table, values)
    others: tuple[tuple[float, ...], ...] = ()  # more starting points (Nelder-Mead is local)


def _standard_start(spec: RigFile, axis: str) -> list[float]:
    g, J = getattr(spec.controllers.standard, axis), getattr(spec.axes, axis).inertia_kgm2
    wc = g.kp / J
    return [wc / (2 * math.pi), g.kp * wc / g.ki, wc / math.sqrt(g.kv / g.kp)]


def _standard_apply(spec: RigFile, axis: str, x: dict) -> tuple[str, dict]:
    J = getattr(spec.axes, axis).inertia_kgm2
    return "standard", standard_gains(J, x["design_hz"], x["integral_ratio"], x["double_ratio"])


def _table_start(table: str, names: tuple[str, ...]):
    def start(spec: RigFile, axis: str) -> list[float]:
        t = getattr(getattr(spec.controllers, table), axis)
        return [max(float(getattr(t, n)), 1e-3) for n in names]

    return start


def _table_apply(table: str):
    def apply(spec: RigFile, axis: str, x: dict) -> tuple[str, dict]:
        return table, dict(x)

    return apply


def _sdf_start(table: str):
    """Start of an SDF-LQR table: its bandwidth (the radius of the Butterworth pattern,
    (q_integral / (r J^2))^(1/6)) and its electronic inertia."""

    def start(spec: RigFile, axis: str) -> list[float]:
        w, J = (
            getattr(getattr(spec.controllers, table), axis),
            getattr(spec.axes, axis).inertia_kgm2,
        )
        hz = (w.q_integral / (w.r * J * J)) ** (1 / 6) / (2 * math.pi)
        return [hz, max(w.inertia_ratio, 1e-3)]

    return start


def _sdf_apply(table: str):
    def apply(spec: RigFile, axis: str, x: dict) -> tuple[str, dict]:
        J = getattr(spec.axes, axis).inertia_kgm2
        r = getattr(getattr(spec.controllers, table), axis).r
        q = (2 * math.pi * x["bandwidth_hz"]) ** 6 * J * J * r
        return table, {"q_integral": q, "inertia_ratio": x["inertia_ratio"]}

    return apply


def _sdf_knobs(table: str, others: tuple[tuple[float, ...], ...]) -> _Knobs:
    """An SDF-LQR table's design variables: its bandwidth and its electronic inertia."""
    return _Knobs(
        ("bandwidth_hz", "inertia_ratio"),
        ((2.0, 150.0), (0.001, 3.0)),
        _sdf_start(table),
        _sdf_apply(table),
        others,
    )


_DOB = ("q_filter_hz", "gain_scale")
# other starting points, soft to stiff: the rig file's design may be unstable on a changed plant
# (a flat penalty Nelder-Mead cannot leave), e.g. the 1 kHz filter's gains at 5 kHz
_DOB_STARTS = ((30.0, 0.4), (80.0, 0.8), (150.0, 0.3))
KNOBS: dict[str, _Knobs] = {
    "standard": _Knobs(
        ("design_hz", "integral_ratio", "double_ratio"),
        ((5.0, 150.0), (0.5, 20.0), (0.5, 60.0)),
        _standard_start,
        _standard_apply,
        ((50.0, 2.0, 3.0), (35.0, 1.5, 3.0)),
    ),
    "accel-loop": _Knobs(
        ("inertia_ratio", "outer_gain_scale", "inner_integral_hz"),
        ((0.01, 5.0), (0.1, 5.0), (0.1, 100.0)),
        _table_start("accel_loop", ("inertia_ratio", "outer_gain_scale", "inner_integral_hz")),
        _table_apply("accel_loop"),
        ((0.1, 1.0, 5.0), (1.0, 1.0, 5.0)),
    ),
    "sdf-lqr": _sdf_knobs("sdf_lqr", ((25.0, 0.05), (25.0, 0.5))),
    "sdf-ff": _sdf_knobs("sdf_ff", ((20.0, 0.05), (20.0, 0.5))),
    "dob": _Knobs(
        _DOB,
        ((5.0, 400.0), (0.1, 5.0)),
        _table_start("dob", _DOB),
        _table_apply("dob"),
        _DOB_STARTS,
    ),
    "dob-ff": _Knobs(
        _DOB,
        ((5.0, 400.0), (0.1, 5.0)),
        _table_start("dob_ff", _DOB),
        _table_apply("dob_ff"),
        _DOB_STARTS,
    ),
}
"""Each tunable controller's design variables; the rest of its table stays as the rig file has it."""


@dataclass
class Target:
    """Margins to tune to: a window around the thesis's (two-sided), or minimums (one-sided)."""

    pm: float
    gm: float
    pm_tol: float | None = None  # None: pm and gm are minimums
    gm_tol: float | None = None

    def violation(self, pm: float, gm: float) -> float:
        """0 inside, else how far outside (in tolerances: deg/3 + dB)."""
        if self.pm_tol is None or self.gm_tol is None:
            return max(0.0, self.pm - pm) / 3.0 + max(0.0, self.gm - gm)
        return max(0.0, abs(pm - self.pm) - self.pm_tol) / 3.0 + max(
            0.0, abs(gm - self.gm) - self.gm_tol
        )


def targets_for(axis: str, name: str, pm: float | None, gm: float | None) -> list[Target]:
    """The margin targets, tried in order.

    Parameters
    ----------
    axis : {'az', 'el'}
        The axis.
    name : str
        A controller name.
    pm, gm : float or None
        Minimum phase (deg) and gain (dB) margins; None: the default for the controller.

    Returns
    -------
    list of Target
        The thesis's window for its controllers (3.4; +-3 deg / +-1 dB, then +-6 / +-2) unless
        minimums are given; otherwise one one-sided target, PM >= 30 / GM >= 6 by default.
    """
    if pm is not None or gm is not None or (axis, name) not in THESIS_MARGINS:
        return [Target(30.0 if pm is None else pm, 6.0 if gm is None else gm)]
    tpm, tgm = THESIS_MARGINS[(axis, name)]
    return [Target(tpm, tgm, a, b) for a, b in THESIS_TOLERANCES]


def _rows(name: str) -> tuple[str, ...]:
    """The controllers whose margins a design sets: the standard's gains are the lte's too."""
    return ("standard", "lte") if name == "standard" else (name,)


def tune(
    spec: RigFile,
    axis: str,
    name: str,
    pm: float | None = None,
    gm: float | None = None,
    max_evaluations: int = 120,
    progress: Callable[[int], None] | None = None,
) -> tuple[dict, RigFile]:
    """The stiffest design of one controller on one axis within its target margins.

    Minimizes the mean log of the predicted Table 3.1 cells (the Coulomb friction error through
    the loop's dynamic stiffness, :func:`hil.control.loop_model.friction_error_std`) over the
    controller's design variables (:data:`KNOBS`), with the margins of :func:`targets_for` as a
    penalty, by Nelder-Mead (scipy) in log space from the rig file's design and a few other
    starting points. One PII2 serves the standard and the lte controllers (3.4.2), so the
    standard design is held to the lte's margins as well.

    Parameters
    ----------
    spec : RigFile
        The validated rig file.
    axis : {'az', 'el'}
        The axis.
    name : str
        A tunable controller name (:data:`TUNABLE`).
    pm, gm : float, optional
        Minimum phase (deg) and gain (dB) margins instead of the thesis's window.
    max_evaluations : int, optional
        Loop-model evaluations per target.
    progress : callable, optional
        Called with the number of evaluations so far.

    Returns
    -------
    values : dict
        The design variables and the table values they set, with the margins reached.
    spec : RigFile
        The rig file with them.

    Raises
    ------
    ValueError
        When no design meets the widest target, or the controller's table is missing.
    """
    from scipy.optimize import minimize

    from hil.control.design import make_controller
    from hil.control.loop_model import analyze, friction_error_std
    from hil.thesis import FREQUENCIES_HZ

    if name not in KNOBS:
        raise ValueError(f"{name!r} has no design variables to tune (tunable: {', '.join(KNOBS)})")
    why = missing_table(spec, name)
    if why:
        raise ValueError(f"{why} to tune")
    knobs = KNOBS[name]
    rows = _rows(name)
    lo = np.log([b[0] for b in knobs.bounds])
    hi = np.log([b[1] for b in knobs.bounds])
    count = [0]

    def design(x: np.ndarray) -> tuple[dict, str, dict, RigFile]:
        v = dict(zip(knobs.names, np.exp(np.clip(x, lo, hi)).tolist()))
        table, values = knobs.apply(spec, axis, v)
        return v, table, values, with_values(spec, table, axis, **values)

    # each row's targets (the lte keeps its own thesis margins, the fallback the controller's)
    row_targets = {row: targets_for(axis, row, pm, gm) for row in rows}
    if name in ("dob", "dob-ff"):
        row_targets["fallback"] = targets_for(axis, name, pm, gm)

    def violation(margins: dict, stage: int) -> float:
        return sum(
            row_targets[row][min(stage, len(row_targets[row]) - 1)].violation(*m)
            for row, m in margins.items()
        )

    def evaluate(x: np.ndarray, stage: int) -> tuple[float, dict | None]:
        count[0] += 1
        if progress is not None:
            progress(count[0])
        v, table, values, trial = design(x)
        margins = {}
        outside = float(np.sum(np.maximum(0, lo - x) + np.maximum(0, x - hi)))
        for row in rows:
            a = analyze(row, axis, trial)
            if not a.stable:
                return 1e3 + outside, None
            margins[row] = (a.phase_margin_deg, a.gain_margin_db)
        if name in ("dob", "dob-ff"):  # the scaled standard law it falls back to keeps them too
            std = make_controller(name, axis, trial, 1.0 / trial.loop.rate_hz).std
            a = analyze("standard", axis, trial, gains=std)
            if not a.stable:
                return 1e3 + outside, None
            margins["fallback"] = (a.phase_margin_deg, a.gain_margin_db)
        cells = [friction_error_std(name, axis, trial, f) for f in FREQUENCIES_HZ]
        objective = float(np.mean(np.log(np.asarray(cells) * 1e6)))
        bad = outside + violation(margins, stage)
        info = {"variables": v, "table": table, "values": values, "margins": margins, "bad": bad}
        return objective + 10.0 * bad, info

    starts = [knobs.start(spec, axis), *knobs.others]
    stages = max(len(t) for t in row_targets.values())
    last = stages - 1
    # the target window first; when no design is inside it, the design nearest to it (violation
    # weighted against stiffness) inside the widest window, which is never left
    best: list = [math.inf, None]
    info = None
    for stage in range(min(stages, 2)):

        def f(x: np.ndarray, nearest: bool = stage > 0) -> float:
            value, info = evaluate(x, 0)
            if nearest and info is not None:
                hard = violation(info["margins"], last)
                value += 1e3 * hard
                info = {**info, "bad": hard}
            if info is not None and value < best[0] and (not nearest or info["bad"] <= 1e-9):
                best[:] = [value, info]
            return value

        best[:] = [math.inf, None]
        for x0 in starts:
            minimize(
                f,
                np.clip(np.log(x0), lo, hi),
                method="Nelder-Mead",
                options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-4},
            )
        info = best[1]
        if info is not None and info["bad"] <= 1e-9:
            break
    if info is None or info["bad"] > 1e-9:
        t = row_targets[name if name in row_targets else rows[0]][-1]
        raise NoDesignError(
            f"{axis} {name}: no design within the margins "
            + (
                f"{t.pm:g} +- {t.pm_tol:g} deg / {t.gm:g} +- {t.gm_tol:g} dB"
                if t.pm_tol is not None
                else f"PM >= {t.pm:g} deg / GM >= {t.gm:g} dB"
            )
        )
    result = {**info["variables"], **info["values"]}
    result["margins"] = {k: [round(m[0], 2), round(m[1], 2)] for k, m in info["margins"].items()}
    return result, with_values(spec, info["table"], axis, **info["values"])


def changed_fields(before: RigFile, after: RigFile, table: str, axis: str) -> dict:
    """The fields of ``[controllers.<table>.<axis>]`` that differ between two rig files: what a
    tuning changed, including fields the file left at their defaults.

    Parameters
    ----------
    before, after : RigFile
        The rig file before and after tuning.
    table : str
        The controller table, e.g. ``standard`` or ``sdf_lqr``.
    axis : {'az', 'el'}
        The axis.

    Returns
    -------
    dict
        Field name to its new value.
    """
    old = getattr(getattr(before.controllers, table), axis).model_dump()
    new = getattr(getattr(after.controllers, table), axis).model_dump()
    return {k: v for k, v in new.items() if v != old.get(k)}


def write_rig(source_text: str, updates: list[tuple[str, str, dict]], path: Path) -> None:
    """Write the rig file with ``[controllers.<table>.<axis>]`` values set, comments kept.

    Parameters
    ----------
    source_text : str
        The rig file's TOML text.
    updates : list of (table, axis, values)
        The tables to change and their new field values (added where the file has none).
    path : Path
        Where to write it.
    """
    doc = tomlkit.parse(source_text)
    for table, axis, values in updates:
        t = doc["controllers"][table][axis]
        for k, v in values.items():
            t[k] = float(f"{v:.6g}")
    Path(path).write_text(tomlkit.dumps(doc))

"""Calibrating what the margins leave free on one column of Table 3.2 (``hil design
--calibrate HZ``): the validation that holds the other columns out.

The thesis states each design's margins (3.4) and its simulated cells (Table 3.2), not the
parameters between them (:mod:`hil.control.design_space`). This picks, per axis and thesis
controller, the design within +-3 deg / +-1 dB of the thesis's margins whose loop-model cell at
one Table 3.1 frequency is nearest the thesis's, keeping GM >= 1 dB and PM >= 10 deg at the
structure's stiffness x0.65 and x1.35 (squared log ratio; the standard and the lte
share one PII2 and are fitted together, 3.4.2), the design space's rule (its preferred values)
and the margins' distance to the thesis's settling what is left. Where no design lies in the
window (the azimuth sdf-lqr), the one nearest the cell that keeps the tuning's gain-margin
floor. The cells at the other frequencies are then predictions the campaign tests.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

import numpy as np

from hil.config.controllers import missing_table
from hil.control.design_space import (
    designable,
    point_at,
    predicted_cells,
    rows_of,
    rule_violation,
    space_of,
)
from hil.control.tuning import GM_FLOOR_DB, THESIS_TOLERANCES, NoDesignError, Target
from hil.thesis import FREQUENCIES_HZ, REFERENCES, THESIS_CONTROLLERS, THESIS_MARGINS

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile

MARGIN_WEIGHT = 1e-3
"""Weight of the margins' squared distance to the thesis's (in tolerances) against the squared
log ratio of the calibrated cell."""

RULE_WEIGHT = 1e-2
"""Weight of the design space's preferred values (squared log distance): with the margins',
what settles the parameters the fitted cell leaves free (the tuning's rule, as for the design
point: a PII2's zeros near w_c/2.5 and w_c/4, not a lightly damped pair the fit could use)."""


def calibrated() -> tuple[str, ...]:
    """The controllers ``--calibrate`` sets: the thesis's with a design space of their own (the
    lte through the standard's PII2)."""
    return tuple(n for n in THESIS_CONTROLLERS if n in designable())


ROBUST_FLOOR = (10.0, 1.0)
"""PM (deg) and GM (dB) every calibrated design keeps at the structure's stiffness x0.65 and
x1.35 (:func:`hil.control.loop_model.margins_at_stiffness`)."""


def _fragility(spec: RigFile, axis: str, row: str) -> float:
    """How far a design falls below :data:`ROBUST_FLOOR` at the structure's range ends."""
    from hil.control.loop_model import margins_at_stiffness

    ends = margins_at_stiffness(row, axis, spec) or {}
    out = 0.0
    for m in ends.values():
        if not m["stable"]:
            return 10.0
        out += max(0.0, ROBUST_FLOOR[0] - m["phase_margin_deg"]) / 3.0
        out += max(0.0, ROBUST_FLOOR[1] - m["gain_margin_db"])
    return out


def calibrate(
    spec: RigFile,
    axis: str,
    name: str,
    column_hz: float,
    reference: str = "table-3.2",
    max_evaluations: int = 150,
    progress: Callable[[int], None] | None = None,
) -> tuple[dict, RigFile]:
    """The design within the thesis's margin window whose cell at ``column_hz`` is nearest the
    reference's.

    Parameters
    ----------
    spec : RigFile
        The validated rig file (its design is the first starting point).
    axis : {'az', 'el'}
        The axis.
    name : str
        One of :func:`calibrated`.
    column_hz : float
        The Table 3.1 frequency whose cells the design is fitted to.
    reference : str, optional
        The reference table (:data:`hil.thesis.REFERENCES`).
    max_evaluations : int, optional
        Loop-model evaluations per starting point (Nelder-Mead, scipy, in log space).
    progress : callable, optional
        Called with the number of evaluations so far.

    Returns
    -------
    values : dict
        The design's parameters and table values, its margins and the fitted cells
        (``cells_urad``: row -> [ours, the reference's]).
    spec : RigFile
        The rig file with them.

    Raises
    ------
    NoDesignError
        No stable design at all (the rig file's stays).
    """
    from scipy.optimize import minimize

    if name not in calibrated():
        raise ValueError(f"{name!r} cannot be calibrated (one of {', '.join(calibrated())})")
    why = missing_table(spec, name)
    if why:
        raise ValueError(f"{why} to calibrate")
    table = REFERENCES[reference]
    rows = rows_of(name)
    if any((axis, r, column_hz) not in table for r in rows):
        raise ValueError(f"{reference} has no {column_hz:g} Hz column")
    space = space_of(name)
    names = space.names
    lo, hi = space.bounds_of(names)
    (pt, gt), _ = THESIS_TOLERANCES
    window = {r: Target(*THESIS_MARGINS[(axis, r)], pt, gt) for r in rows}
    f = _Fit(spec, axis, name, column_hz, table, window, space, progress)
    seeds = _band_seeds(spec, axis, rows, table, column_hz, names, lo, hi)
    for f.floor in (False, True):
        for x0 in [*seeds, *space.starts(spec, axis, names, f)]:
            minimize(
                f,
                x0,
                method="Nelder-Mead",
                options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-6},
            )
        if f.best[1] is not None:
            break
    _value, p, cells = f.best
    if p is None:
        w = window[rows[0]]
        raise NoDesignError(f"{axis} {name}: no design within the margins {w.text()}")
    result = dict(p.variables) | dict(p.values)
    result["margins"] = {k: [round(m[0], 2), round(m[1], 2)] for k, m in p.margins.items()}
    result["cells_urad"] = {r: [round(cells[r], 2), table[(axis, r, column_hz)]] for r in rows}
    return result, p.spec


class _Fit:
    """The calibration's objective at a search point (log values of the space's parameters):
    the fitted cells' squared log ratio to the reference, plus small weights on the margins'
    distance to the thesis's and on the rule's preferred values, plus the penalty of what
    leaves the window (or, ``floor``, the tuning's gain-margin floor), the rule, robustness
    and the bounds. Keeps the best admissible design as [value, DesignPoint, cells]."""

    def __init__(self, spec, axis, name, column_hz, table, window, space, progress) -> None:
        self.spec, self.axis, self.name, self.column_hz = spec, axis, name, column_hz
        self.table, self.window, self.progress = table, window, progress
        self.names = space.names
        self.lo, self.hi = space.bounds_of(self.names)
        self.rows = rows_of(name)
        self.prefer = [(self.names.index(k), math.log(v)) for k, v in space.prefer.items()]
        self.count = 0
        self.best: list = [math.inf, None, None]
        self.floor = False  # no design in the window: the tuning's gain-margin floor instead

    def __call__(self, x: np.ndarray) -> float:
        self.count += 1
        if self.progress is not None:
            self.progress(self.count)
        spec, axis, rows, column_hz = self.spec, self.axis, self.rows, self.column_hz
        p, outside = point_at(spec, axis, self.name, self.names, self.lo, self.hi, x)
        if not p.stable:
            return 1e3 + outside
        if self.floor:
            bad = sum(max(0.0, GM_FLOOR_DB - p.margins[r][1]) for r in rows)
        else:
            bad = sum(self.window[r].violation(*p.margins[r]) for r in rows)
        bad += rule_violation(p.spec, axis, self.name)
        if bad <= 1e-9 and outside <= 0:  # robust: the structure's range keeps the floor margins
            bad += sum(_fragility(p.spec, axis, r) for r in rows)
        cells = {r: predicted_cells(p.spec, axis, r, [column_hz])[0] for r in rows}
        fit = sum(math.log(cells[r] / self.table[(axis, r, column_hz)]) ** 2 for r in rows)
        near = sum(self.window[r].distance(*p.margins[r]) for r in rows)
        rule = sum((x[i] - v) ** 2 for i, v in self.prefer)
        value = fit + MARGIN_WEIGHT * near + RULE_WEIGHT * rule + 10.0 * (bad + outside)
        if bad <= 1e-9 and outside <= 0 and value < self.best[0]:
            self.best[:] = [value, p, cells]
        return value


def _band_seeds(spec: RigFile, axis: str, rows, table, column_hz: float, names, lo, hi) -> list:
    """Starting points from a small band (designs within the window, every free parameter
    sampled): per row the two whose cells at the column are nearest the target (a local search
    from the rig file's design alone stays near its cell)."""
    from hil.control.band import band

    seeds = []
    for r in rows:
        b = band(spec, axis, r, samples=8, refine=2)
        target = math.log(table[(axis, r, column_hz)])
        i = FREQUENCIES_HZ.index(column_hz) if column_hz in FREQUENCIES_HZ else None
        near = (
            sorted(b.designs, key=lambda d: abs(math.log(d[2][i]) - target))
            if i is not None
            else []
        )
        seeds += [np.clip(np.log([d[0][k] for k in names]), lo, hi) for d in near[:2]]
    return seeds

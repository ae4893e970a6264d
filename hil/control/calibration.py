"""Calibrating what the margins leave free on one column of Table 3.2 (``hil design
--calibrate HZ``): the validation that holds the other columns out.

The thesis states each design's margins (3.4) and its simulated cells (Table 3.2), not the
parameters between them (:mod:`hil.control.design_space`). This picks, per axis and thesis
controller, the design within +-3 deg / +-1 dB of the thesis's margins whose loop-model cell at
one Table 3.1 frequency is nearest the thesis's (squared log ratio; the standard and the lte
share one PII2 and are fitted together, 3.4.2), the margins' distance to the thesis's settling
what is left. The cells at the other frequencies are then predictions the campaign tests.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

import numpy as np

from hil.control.design_space import SPACES, design_point, predicted_cells, rows_of
from hil.control.names import missing_table
from hil.control.tuning import THESIS_TOLERANCES, NoDesignError, Target
from hil.thesis import REFERENCES, THESIS_CONTROLLERS, THESIS_MARGINS

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile

MARGIN_WEIGHT = 1e-2
"""Weight of the margins' squared distance to the thesis's (in tolerances) against the squared
log ratio of the calibrated cell: it only settles what the cell leaves free."""

CALIBRATED = tuple(n for n in THESIS_CONTROLLERS if n in SPACES)
"""The controllers ``--calibrate`` sets (the lte through the standard's PII2)."""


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
        One of :data:`CALIBRATED`.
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
        No design within the window (the rig file's stays).
    """
    from scipy.optimize import minimize

    if name not in CALIBRATED:
        raise ValueError(f"{name!r} cannot be calibrated (one of {', '.join(CALIBRATED)})")
    why = missing_table(spec, name)
    if why:
        raise ValueError(f"{why} to calibrate")
    table = REFERENCES[reference]
    rows = rows_of(name)
    if any((axis, r, column_hz) not in table for r in rows):
        raise ValueError(f"{reference} has no {column_hz:g} Hz column")
    space = SPACES[name]
    names = space.names
    lo, hi = space.bounds_of(names)
    (pt, gt), _ = THESIS_TOLERANCES
    window = {r: Target(*THESIS_MARGINS[(axis, r)], pt, gt) for r in rows}
    count = [0]
    best: list = [math.inf, None, None]

    def f(x: np.ndarray) -> float:
        count[0] += 1
        if progress is not None:
            progress(count[0])
        outside = float(np.sum(np.maximum(0, lo - x) + np.maximum(0, x - hi)))
        p = design_point(spec, axis, name, dict(zip(names, np.exp(np.clip(x, lo, hi)).tolist())))
        if not p.stable:
            return 1e3 + outside
        bad = sum(window[r].violation(*p.margins[r]) for r in rows)
        cells = {r: predicted_cells(p.spec, axis, r, [column_hz])[0] for r in rows}
        fit = sum(math.log(cells[r] / table[(axis, r, column_hz)]) ** 2 for r in rows)
        near = sum(window[r].distance(*p.margins[r]) for r in rows)
        value = fit + MARGIN_WEIGHT * near + 10.0 * (bad + outside)
        if bad <= 1e-9 and outside <= 0 and value < best[0]:
            best[:] = [value, p, cells]
        return value

    start = space.start(spec, axis)
    for x0 in [start, *(o for o in space.others if len(o) == len(names))]:
        minimize(
            f,
            np.clip(np.log(x0), lo, hi),
            method="Nelder-Mead",
            options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-6},
        )
    _value, p, cells = best
    if p is None:
        w = window[rows[0]]
        raise NoDesignError(f"{axis} {name}: no design within the margins {w.text()}")
    result = dict(p.variables) | dict(p.values)
    result["margins"] = {k: [round(m[0], 2), round(m[1], 2)] for k, m in p.margins.items()}
    result["cells_urad"] = {r: [round(cells[r], 2), table[(axis, r, column_hz)]] for r in rows}
    return result, p.spec

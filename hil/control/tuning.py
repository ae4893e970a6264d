"""Auto-tuning (`hil design --tune`): the thesis's design point of each controller (3.4).

For the thesis's four controllers the design is the one nearest to the margins the thesis
states for it (3.4), in tolerances (deg/3, dB): the standard and the lte share one PII2 fitted
to both margin pairs together (3.4.2). The design space's rule (:mod:`hil.control.design_space`)
settles what the margins leave free; the objective never looks at Table 3.2. No design has a
gain margin below :data:`GM_FLOOR_DB`; where the plant allows none near the thesis's margins
(the azimuth sdf-lqr), the nearest one above it is given. For the beyond-thesis
controllers, and with --pm / --gm, the targets are minimums and the design is the stiffest
within them (the loop model's Table 3.1 cells). The result can be written into a rig file with
its comments kept (tomlkit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np
import tomlkit

from hil.config.controllers import missing_table
from hil.control.design_space import (  # noqa: F401 - re-exported for the tools
    designable,
    point_at,
    predicted_cells,
    rows_of,
    rule_violation,
    space_of,
    standard_gains,
    with_values,
)
from hil.control.kind import controller_kind
from hil.thesis import THESIS_MARGINS

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


class NoDesignError(ValueError):
    """The search found no design within the margins (the rig file's gains stay)."""


THESIS_TOLERANCES = ((3.0, 1.0), (6.0, 2.0))
"""Margin windows around the thesis's (deg, dB): the target, then the limit never to leave."""

GM_FLOOR_DB = 3.0
"""No thesis design is picked below this gain margin (the thesis's smallest, its sdf-lqr's):
the azimuth sdf-lqr at 1.2 dB oscillated on the robustness sweep's softer structures."""

RULE_WEIGHT = 1e-3
"""Weight of the design space's preferred values against the margins' distance (squared, in
tolerances): small, so that it only settles what the margins leave free."""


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

    def distance(self, pm: float, gm: float) -> float:
        """Squared distance to the window's centre in its tolerances (two-sided targets)."""
        return ((pm - self.pm) / (self.pm_tol or 3.0)) ** 2 + (
            (gm - self.gm) / (self.gm_tol or 1.0)
        ) ** 2

    def text(self) -> str:
        if self.pm_tol is None or self.gm_tol is None:
            return f"PM >= {self.pm:g} deg / GM >= {self.gm:g} dB"
        return f"{self.pm:g} +- {self.pm_tol:g} deg / {self.gm:g} +- {self.gm_tol:g} dB"


def targets_for(axis: str, name: str, pm: float | None, gm: float | None) -> list[Target]:
    """The margin targets: the thesis's window, then the limit never to leave.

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


def tune(
    spec: RigFile,
    axis: str,
    name: str,
    pm: float | None = None,
    gm: float | None = None,
    max_evaluations: int = 120,
    progress: Callable[[int], None] | None = None,
) -> tuple[dict, RigFile]:
    """The thesis's design point of one controller on one axis, or the stiffest design within
    given minimums.

    Thesis controllers without --pm / --gm: minimizes the squared distance of each row's
    margins to the thesis's (:meth:`Target.distance`; the standard's rows are the standard and
    the lte, 3.4.2), plus :data:`RULE_WEIGHT` times the squared log distance of the rule's
    preferred values, over the design space's tuned parameters, never below GM_FLOOR_DB.
    Otherwise: minimizes the mean log of the predicted Table 3.1 cells with the minimums as a
    penalty. Nelder-Mead (scipy) in log space from the rig file's design and a few other
    starting points.

    Parameters
    ----------
    spec : RigFile
        The validated rig file.
    axis : {'az', 'el'}
        The axis.
    name : str
        A controller with a design space of its own (:func:`designable`; the lte has none:
        the thesis keeps the standard's gains, 3.4.2, so the standard's tuning holds its margins).
    pm, gm : float, optional
        Minimum phase (deg) and gain (dB) margins instead of the thesis's window.
    max_evaluations : int, optional
        Loop-model evaluations per starting point.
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

    kind = controller_kind(name)
    if kind.space is None:
        raise ValueError(
            f"{name!r} has no design variables to tune (tunable: {', '.join(designable())})"
        )
    why = missing_table(spec, name)
    if why:
        raise ValueError(f"{why} to tune")
    space = kind.space
    names = space.tuned
    lo, hi = space.bounds_of(names)
    rows = rows_of(name)
    row_targets = {row: targets_for(axis, row, pm, gm) for row in rows}
    if kind.fallback_tuned:
        row_targets["fallback"] = targets_for(axis, name, pm, gm)
    f = _Objective(spec, axis, name, names, lo, hi, row_targets, space, progress)
    for x0 in space.starts(spec, axis, names, f):
        minimize(
            f,
            x0,
            method="Nelder-Mead",
            options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-5},
        )
    p = f.best[1]
    if p is None:
        t = row_targets[name if name in row_targets else rows[0]][-1]
        raise NoDesignError(f"{axis} {name}: no design within the margins {t.text()}")
    result = {k: v for k, v in p.variables.items() if k in names} | dict(p.values)
    result["margins"] = {k: [round(m[0], 2), round(m[1], 2)] for k, m in p.margins.items()}
    return result, p.spec


class _Objective:
    """The tuning's objective at a search point (log values of ``names``): for the thesis's
    windows the squared distance of each row's margins to the window's centre plus the rule's
    preferred values (weighted by :data:`RULE_WEIGHT`), never below GM_FLOOR_DB; for minimums
    the mean log of the predicted Table 3.1 cells; plus the penalty of what breaks a limit or
    leaves the bounds. Keeps the best admissible design as [value, DesignPoint]."""

    def __init__(self, spec, axis, name, names, lo, hi, row_targets, space, progress) -> None:
        self.spec, self.axis, self.name, self.names = spec, axis, name, names
        self.lo, self.hi, self.row_targets, self.progress = lo, hi, row_targets, progress
        self.nearest = all(t[0].pm_tol is not None for t in row_targets.values())
        self.prefer = [(names.index(k), math.log(v)) for k, v in space.prefer.items() if k in names]
        self.count = 0
        self.best: list = [math.inf, None]

    def __call__(self, x: np.ndarray) -> float:
        self.count += 1
        if self.progress is not None:
            self.progress(self.count)
        axis, name, targets = self.axis, self.name, self.row_targets
        p, outside = point_at(self.spec, axis, name, self.names, self.lo, self.hi, x)
        if not p.stable:
            return 1e3 + outside
        if self.nearest:  # the gain-margin floor, not the window, is the limit never to cross
            hard = sum(max(0.0, GM_FLOOR_DB - m[1]) for m in p.margins.values())
            hard += rule_violation(p.spec, axis, name)
            value = sum(targets[r][0].distance(*m) for r, m in p.margins.items())
            value += RULE_WEIGHT * sum((x[i] - v) ** 2 for i, v in self.prefer)
        else:
            hard = sum(targets[r][-1].violation(*m) for r, m in p.margins.items())
            cells = [predicted_cells(p.spec, axis, name)]
            value = float(np.mean(np.log(np.asarray(cells))))
        value += 10.0 * (outside + hard)
        if hard <= 1e-9 and outside <= 0 and value < self.best[0]:
            self.best[:] = [value, p]
        return value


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

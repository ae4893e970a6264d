"""The bearings' stiction by a profile scan on the friction runs' break-away ramps.

A stiction moves the residuals only through when a stuck bearing breaks away, and that moment
moves by whole plant substeps: the cost is a staircase in the stiction, flat between steps, so
a gradient step finds no slope (measured: a Jacobian column of zeros 6 % from the truth). The
ramp of ``hil identify friction`` raises the torque slowly from rest (2 x the rig file's
stiction in 2 s), so every 1 % of stiction is ~10 ms of break-away: a scan over the excess of
the stiction over the Coulomb friction, then a bounded refinement, finds it; its 95 % interval
is where the cost stays within 3.84 s^2 (times the residuals' autocorrelation) of its least.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize

from hil.fit.problem import Problem

SPAN = 0.4  # the scan: excess from 0 to 40 % of the Coulomb friction
POINTS = 21


def scan_stiction(
    problem: Problem, values: dict[str, float], axis: str, autocorrelation
) -> tuple[float, float, float]:
    """(stiction, low, high) of ``axis`` (N m), the other parameters at ``values``."""
    items = [
        problem.items[i]
        for i in range(len(problem.items))
        if problem.items[i][0].log.axis == axis and problem.items[i][0].log.procedure == "friction"
    ]
    fc = values[f"{axis}.coulomb"]

    def residuals(excess: float) -> np.ndarray:
        v = dict(values)
        v[f"{axis}.stiction"] = fc + excess
        model = problem.model(v)
        return np.concatenate([problem.log_residuals(model, a, w) for a, w in items])

    grid = list(np.linspace(0.0, SPAN * fc, POINTS))
    costs = [float(r @ r) for r in map(residuals, grid)]
    k = int(np.argmin(costs))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    best = optimize.minimize_scalar(
        lambda e: float(np.sum(residuals(e) ** 2)),
        bounds=(lo, hi), method="bounded", options={"xatol": 0.002 * fc},
    )  # fmt: skip
    e_best, r_best = (best.x, residuals(best.x)) if best.fun < costs[k] else (grid[k], None)
    r_best = residuals(e_best) if r_best is None else r_best
    c_best = float(r_best @ r_best)
    grid.append(e_best)
    costs.append(c_best)
    s2 = c_best / max(r_best.size - 1, 1)
    limit = c_best + 3.84 * s2 * autocorrelation(r_best)
    order = np.argsort(grid)
    g, c = np.array(grid)[order], np.array(costs)[order]
    inside = np.nonzero(c <= limit)[0]
    # the interval reaches to the first grid points outside (a staircase: no interpolation)
    low = g[max(inside.min() - 1, 0)] if inside.min() > 0 else 0.0
    high = g[min(inside.max() + 1, len(g) - 1)]
    return fc + e_best, fc + low, fc + high

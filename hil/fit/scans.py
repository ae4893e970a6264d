"""The bearings' friction by profile scans on the friction runs: the Coulomb friction on the
constant-rate legs, the stiction on the break-away ramp.

A friction error makes the replay stick where the bench slid, or slide where it stuck: the cost
is a narrow well around the true Coulomb friction (+-3 %) in a rugged plateau, where a gradient
step from 20 % off finds no way down (measured: a hidden plant whose standard loop oscillates at
the output limit through its friction run, and whose identified friction is then 3.5x off). A
scan over +-50 % of the start in 5 % steps, then +-5 % in 1 % steps, lands in the well; the
least squares then refines it with the other parameters.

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

from hil.fit.parallel import Replays
from hil.fit.problem import Problem, Window
from hil.fit.start import breakaway_tick

SPAN = 1.0  # the scan: excess from 0 to 100 % of the Coulomb friction
POINTS = 26
AFTER_BREAKAWAY_TICKS = 100  # the scan's ramp window ends 0.1 s after the recorded break-away


COULOMB_COARSE, COULOMB_FINE = (0.5, 11), (0.1, 11)  # (+- fraction, points)


def _friction_items(problem: Problem, axis: str) -> list[int]:
    return [
        i
        for i, (a, _) in enumerate(problem.items)
        if a.log.axis == axis and a.log.procedure == "friction"
    ]


def _costs(replays: Replays, tasks: list[tuple[dict, list]], roles) -> list[float]:
    """Sum of squared residuals per (values, [(item, windows or None)]), all replayed at once."""
    flat = [(v, i, w, roles) for v, parts in tasks for i, w in parts]
    res = iter(replays.run(flat))
    return [sum(float(r @ r) for r in [next(res) for _ in parts]) for _, parts in tasks]


def scan_coulomb(replays: Replays, values: dict[str, float], axis: str) -> float:
    """The Coulomb friction of ``axis`` (N m) that best replays its friction runs' legs."""
    items = [(i, None) for i in _friction_items(replays.problem, axis)]
    name = f"{axis}.coulomb"
    best = values[name]
    for span, points in (COULOMB_COARSE, COULOMB_FINE):
        grid = best * (1 + np.linspace(-span, span, points))
        tasks = [({**values, name: float(fc)}, items) for fc in grid]
        best = float(grid[int(np.argmin(_costs(replays, tasks, ("legs",))))])
    return best


def scan_stiction(
    replays: Replays, values: dict[str, float], axis: str, autocorrelation
) -> tuple[float, float, float]:
    """(stiction, low, high) of ``axis`` (N m), the other parameters at ``values``."""
    problem = replays.problem
    fc = values[f"{axis}.coulomb"]
    name = f"{axis}.stiction"
    # each ramp up to just after its recorded break-away: later, the Coulomb friction acts
    cut = []
    for i in _friction_items(problem, axis):
        a, wins = problem.items[i]
        k = breakaway_tick(a)
        for w in wins:
            if w.role == "ramp":
                end = w.k1 if k is None else min(w.k1, k + AFTER_BREAKAWAY_TICKS)
                cut.append((i, [Window(w.k0, w.kc, end, True, "ramp")]))

    def residuals(excess: float) -> np.ndarray:
        v = {**values, name: fc + excess}
        return np.concatenate(replays.run([(v, i, w, None) for i, w in cut]))

    grid = list(np.linspace(0.0, SPAN * fc, POINTS))
    costs = _costs(replays, [({**values, name: fc + e}, cut) for e in grid], None)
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

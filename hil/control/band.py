"""What the thesis's margins alone prove (``hil design --band``): per Table 3.1 cell, the lowest
and highest error that a design within the margin window predicts.

The thesis states each design's margins (3.4) but not the parameters the margins leave free
(:mod:`hil.control.design_space`). This samples those: scrambled Sobol' points over every free
parameter but the loop gain, and along each, a scan of the loop-gain parameter
(:attr:`DesignSpace.gain`) that keeps the designs whose margins lie within the window
(+-3 deg / +-1 dB by default) and that are stable. Each kept design's Table 3.1 cells come
from the loop model (:func:`hil.control.loop_model.friction_error_std`); the band of a cell is
their minimum and maximum. A band is a sample's range, so it can only widen with more samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from hil.control.design_space import (
    DesignPoint,
    design_point,
    predicted_cells,
    space_of,
    with_values,
)
from hil.control.kind import controller_kind
from hil.thesis import FREQUENCIES_HZ, THESIS_MARGINS

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile

GAIN_STEPS = 8
"""Points of the coarse loop-gain scan per sample (log-spaced over the parameter's bounds)."""

POINTS = 800
"""Frequencies of the band's margin grid (:func:`hil.control.loop_model.margin_grid`)."""


@dataclass
class Band:
    """One controller's band on one axis."""

    axis: str
    controller: str
    window: tuple[float, float, float, float]  # PM, GM, their tolerances
    low: list[float] = field(default_factory=list)  # urad per Table 3.1 frequency
    high: list[float] = field(default_factory=list)
    designs: list[tuple[dict, tuple[float, float], list[float]]] = field(default_factory=list)
    samples: int = 0  # shapes sampled

    @property
    def found(self) -> int:
        return len(self.designs)


def _inside(p: DesignPoint, row: str, window) -> bool:
    pm, gm, pt, gt = window
    m = p.margins.get(row)
    return p.stable and m is not None and abs(m[0] - pm) <= pt and abs(m[1] - gm) <= gt


def band(
    spec: RigFile,
    axis: str,
    controller: str,
    samples: int = 16,
    seed: int = 1,
    refine: int = 4,
    pm_tol: float = 3.0,
    gm_tol: float = 1.0,
    progress: Callable[[], None] | None = None,
) -> Band:
    """Sample the designs of one thesis controller within its margin window.

    Parameters
    ----------
    spec : RigFile
        The validated rig file (its plant, sensors and filter; the controller tables are the
        starting designs only).
    axis : {'az', 'el'}
        The axis.
    controller : str
        One of the thesis's controllers (its margins are in 3.4).
    samples : int, optional
        Sobol' points over the free parameters but the loop gain (rounded up to a power of 2).
    seed : int, optional
        The Sobol' scrambling and the random search's seed (the same seed, the same band).
    refine : int, optional
        Steps of the random search from each cell's lowest and highest design.
    pm_tol, gm_tol : float, optional
        The window's half widths, deg and dB.
    progress : callable, optional
        Called once per sample.

    Returns
    -------
    Band
        low / high are empty when no design lies within the window.
    """
    from scipy.stats import qmc

    pm, gm = THESIS_MARGINS[(axis, controller)]
    window = (pm, gm, pm_tol, gm_tol)
    space = space_of(controller)
    shape = [n for n in space.names if n != space.gain]
    lo, hi = space.bounds_of(tuple(shape))
    glo, ghi = space.bounds_of((space.gain,))
    gains = np.exp(np.linspace(glo[0], ghi[0], GAIN_STEPS))
    out = Band(axis, controller, window)
    n = 1 << max(0, math.ceil(math.log2(max(1, samples))))
    points = qmc.Sobol(len(shape), scramble=True, seed=seed).random(n)
    start = dict(zip(space.names, space.start(spec, axis)))
    # the rig file's own design first: it is often inside the window already
    first = np.clip((np.log([start[k] for k in shape]) - lo) / (hi - lo), 0.0, 1.0)

    keep = _keeper(spec, axis, controller, space, start, gains, window, out, progress)
    # the global phase: the rig file's design, then the Sobol' points
    for u in np.vstack([first, points]):
        out.samples += 1
        keep(dict(zip(shape, np.exp(lo + u * (hi - lo)).tolist())))
    _extremes(out, keep, space, shape, refine, np.random.default_rng(seed))
    return _finished(out)


def _keeper(spec: RigFile, axis: str, controller: str, space, start, gains, window, out, progress):
    """keep(base): the designs of one shape within the window, with their cells (kept in
    ``out``): scaled to the window from where it is, or scanned over the loop gain."""
    from hil.control.loop_model import closed_loop_poles

    def keep(base: dict) -> list[tuple[dict, list[float]]]:
        if space.scale is not None:  # scaled to the window from where it is
            trials = _scaled(
                spec, axis, controller, {space.gain: start[space.gain], **base}, window
            )
        else:
            trials = _scanned(spec, axis, controller, base, gains, window)
        found = []
        for v, margins in trials:
            table, values = space.apply(spec, axis, {**space.fixed, **v})
            trial = with_values(spec, table, axis, **values)
            if np.abs(closed_loop_poles(controller, axis, trial)).max() < 1.0 - 1e-9:
                cells = predicted_cells(trial, axis, controller)
                out.designs.append((v, margins, cells))
                found.append((v, cells))
        if progress is not None:
            progress()
        return found

    return keep


def _extremes(out: Band, keep, space, shape: list, refine: int, rng) -> None:
    """From the lowest and the highest design of each cell, a random search that moves only to
    designs within the window that lower (raise) that cell further."""
    for i in range(len(FREQUENCIES_HZ)):
        for sign in (1.0, -1.0):
            if not out.designs:
                return
            best = min(out.designs, key=lambda d: sign * d[2][i])
            cur, value = best[0], sign * best[2][i]
            # a scaled space moves its gain too (the shape is the parameters' ratios to it)
            moved = shape + [space.gain] if space.scale is not None else shape
            mlo, mhi = space.bounds_of(tuple(moved))
            for step in range(refine):
                sigma = 0.3 if step < refine // 2 else 0.1
                x = np.log([cur[k] for k in moved]) + sigma * rng.standard_normal(len(moved))
                out.samples += 1
                for v, cells in keep(dict(zip(moved, np.exp(np.clip(x, mlo, mhi)).tolist()))):
                    if sign * cells[i] < value:
                        cur, value = v, sign * cells[i]


def _finished(out: Band) -> Band:
    if out.designs:
        c = np.array([d[2] for d in out.designs])
        out.low, out.high = c.min(axis=0).tolist(), c.max(axis=0).tolist()
    return out


def _scaled(spec: RigFile, axis: str, controller: str, base: dict, window) -> list[tuple]:
    """Designs of one shape within the window, where the loop gain scales exactly: the loop's
    response once, then python-control's margins of k L for gains k across the window's gain
    margins (the gain margin moves by -20 log k; the phase margin is read again)."""
    from hil.control.loop_model import loop_response, margin_grid, margins_frd

    pm, gm, pt, gt = window
    space = space_of(controller)
    table, values = space.apply(spec, axis, {**space.fixed, **base})
    freq = margin_grid(spec, POINTS)
    w = 2 * np.pi * freq
    resp = loop_response(controller, axis, with_values(spec, table, axis, **values), freq)
    gm0 = margins_frd(resp, w)[1]
    if not np.isfinite(gm0) or gm0 <= 0:
        return []
    out = []
    for target in gm + gt * np.linspace(-0.8, 0.8, 3):
        k = 10 ** ((20 * math.log10(gm0) - target) / 20)
        pm_k, gm_k = margins_frd(k * resp, w)[:2]
        gm_db = 20 * math.log10(gm_k) if np.isfinite(gm_k) and gm_k > 0 else math.inf
        if abs(pm_k - pm) <= pt and abs(gm_db - gm) <= gt:
            assert space.scale is not None
            v = {n: x * k ** space.scale.get(n, 0) for n, x in base.items()}
            out.append((v, (pm_k, gm_db)))
    return out


def _scanned(spec: RigFile, axis: str, controller: str, base: dict, gains, window) -> list[tuple]:
    """Designs of one shape within the window, by a scan of the loop-gain parameter: coarse,
    then finer between the coarse points around the window's gain margins."""
    pm, gm, pt, gt = window
    space = space_of(controller)

    owner = controller_kind(controller).space_of or controller

    def at(g: float) -> DesignPoint:
        return design_point(spec, axis, owner, {**base, space.gain: g}, (controller,))

    scan = [(float(g), at(float(g))) for g in gains]
    out = [(p.variables, p.margins[controller]) for _g, p in scan if _inside(p, controller, window)]
    for (g0, p0), (g1, p1) in zip(scan, scan[1:]):
        gms = [p.margins[controller][1] for p in (p0, p1) if controller in p.margins]
        if gms and min(gms) <= gm + gt + 3.0 and max(gms) >= gm - gt - 3.0:
            for g in np.exp(np.linspace(math.log(g0), math.log(g1), 6)[1:-1]):
                p = at(float(g))
                if _inside(p, controller, window):
                    out.append((p.variables, p.margins[controller]))
    return out


def band_rows(b: Band, reference: dict) -> list[dict]:
    """The JSON rows of one band: one per Table 3.1 frequency, with the thesis's cell and
    whether it lies inside.

    Parameters
    ----------
    b : Band
        A :func:`band` result.
    reference : dict
        {(axis, controller, frequency_hz): urad}, e.g. Table 3.2.

    Returns
    -------
    list of dict
        ``axis``, ``controller``, ``frequency_hz``, ``band_urad`` ([low, high] or None),
        ``thesis_urad``, ``inside``, ``window`` ([PM, GM, PM tolerance, GM tolerance]),
        ``designs`` (how many were kept).
    """
    rows = []
    for i, f in enumerate(FREQUENCIES_HZ):
        t = reference.get((b.axis, b.controller, f))
        lowhigh = [b.low[i], b.high[i]] if b.low else None
        rows.append(
            {
                "axis": b.axis,
                "controller": b.controller,
                "frequency_hz": f,
                "band_urad": lowhigh,
                "thesis_urad": t,
                "window": list(b.window),
                "inside": bool(
                    lowhigh is not None and t is not None and lowhigh[0] <= t <= lowhigh[1]
                ),
                "designs": b.found,
            }
        )
    return rows

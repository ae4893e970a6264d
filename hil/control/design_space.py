"""Each controller's design space: its free parameters, how they set its rig-file table, and what
one design point gives on the loop model (margins, stability, predicted Table 3.1 cells).

The thesis states each design's margins (3.4) and nothing that pins the rest: the zero placement
of a PII2, the split between the inner and the outer loop, the LQR's weights. So a design space
holds every free parameter (what ``hil design --band`` samples and the calibration searches),
and a *rule* for the ones that the margins leave free when ``hil design --tune`` picks the
thesis's design point (docs/table-3.2.md states each rule):

* the standard PII2 (and the lte, which keeps its gains, 3.4.2): kp = J w_c, ki = kp w_c / ri,
  kv = kp (w_c / rv)^2; three parameters against two margins (four with the lte's); the rule
  keeps the zero pair's damping at or above :data:`ZERO_DAMPING_MIN` and prefers ri = 2.5 and
  rv = 4 where the margins leave a choice;
* the inner acceleration loop (2.4.3): electronic inertia Ka = ratio J, the outer PII2 scaled by
  outer_gain_scale (J + Ka)/(J Ka) (eq. 2.120: scale 1) with its zeros moved by
  outer_integral_scale and outer_double_scale, the inner PI's zero; the rule keeps the outer
  PII2's zero damping at or above :data:`ZERO_DAMPING_MIN` and prefers the three scales at 1,
  eq. 2.120 as written on the standard's PII2;
* the state-derivative LQR (2.4.4): the integral weight (as the Butterworth radius of the
  triple integrator, ``bandwidth_hz``), the electronic inertia, and the angle and rate weights
  relative to the integral's (``angle_weight``, ``rate_weight``); the rule prefers those two at
  0 (the integral alone weighted: the Butterworth pattern), and uses them only as far as the
  margins need (the beyond-thesis sdf-ff holds them at 0);
* the beyond-thesis disturbance observers: Q-filter frequency, gain scale and the zeros of
  their PII2 (the standard's times integral_scale and double_scale).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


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


@dataclass
class DesignSpace:
    """One controller's free parameters (searched and sampled in log space) and how they set
    its table.

    ``fixed`` are the parameters the rule holds (at these values) when the thesis's design
    point is tuned; ``prefer`` the values the rule leans to where the margins leave a choice;
    ``gain`` the parameter that sets the loop gain (the band scans it); ``scale``, where the
    loop gain can be scaled exactly, which parameters scale with it.
    """

    names: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    start: Callable[[RigFile, str], list[float]]
    apply: Callable[[RigFile, str, dict], tuple[str, dict]]  # -> (table, values)
    gain: str
    others: tuple[tuple[float, ...], ...] = ()  # more starting points (of the tuned names)
    fixed: dict[str, float] = field(default_factory=dict)
    prefer: dict[str, float] = field(default_factory=dict)
    scale: dict[str, int] | None = None  # these parameters times k scale the loop by k, exactly

    @property
    def tuned(self) -> tuple[str, ...]:
        """The parameters ``hil design --tune`` searches (the rule fixes the rest)."""
        return tuple(n for n in self.names if n not in self.fixed)

    def starts(self, spec: RigFile, axis: str, names: tuple[str, ...], f, n: int = 16) -> list:
        """Starting points (log) for a local search of ``f`` over ``names``: the rig file's
        design, :attr:`others`, and the two best of ``n`` scrambled Sobol' points (a local
        search from the rig file's design alone stays in its basin, e.g. when the standard it
        builds on has moved)."""
        from scipy.stats import qmc

        lo, hi = self.bounds_of(names)
        start = dict(zip(self.names, self.start(spec, axis)))
        out = [np.clip(np.log([start[k] for k in names]), lo, hi)]
        out += [np.clip(np.log(o), lo, hi) for o in self.others if len(o) == len(names)]
        points = lo + qmc.Sobol(len(names), seed=0).random(n) * (hi - lo)
        scored = sorted(((f(x), i) for i, x in enumerate(points)))
        return out + [points[i] for _v, i in scored[:2]]

    def bounds_of(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Log bounds of ``names``."""
        b = dict(zip(self.names, self.bounds))
        return np.log([b[n][0] for n in names]), np.log([b[n][1] for n in names])


def table_start(table: str, names: tuple[str, ...]):
    """A space's start: the table's current values of ``names`` (at least 1e-3: log space)."""

    def start(spec: RigFile, axis: str) -> list[float]:
        t = getattr(getattr(spec.controllers, table), axis)
        return [max(float(getattr(t, n)), 1e-3) for n in names]

    return start


def table_apply(table: str):
    """A space whose parameters are the table's own fields."""

    def apply(spec: RigFile, axis: str, x: dict) -> tuple[str, dict]:
        return table, dict(x)

    return apply


def space_of(name: str) -> DesignSpace:
    """The design space that sets controller ``name``'s gains (lte: the standard's); ValueError
    naming the designable controllers when it has none."""
    from hil.control.kind import controller_kind

    owner = controller_kind(name).space_of
    space = controller_kind(owner).space if owner is not None else None
    if space is None:
        raise ValueError(
            f"{name!r} has no design variables (designable: {', '.join(designable())})"
        )
    return space


def design_table(name: str) -> str | None:
    """The ``[controllers.X]`` table the design of ``name``'s gains sets (lte: the standard's)."""
    from hil.control.kind import controller_kind

    owner = controller_kind(name).space_of
    return controller_kind(owner).tables[0].name if owner is not None else None


def designable() -> tuple[str, ...]:
    """The registered controllers with a design space of their own (``hil design --tune``)."""
    from hil.control.kind import controller_kinds

    return tuple(k.name for k in controller_kinds() if k.space is not None)


def rows_of(name: str) -> tuple[str, ...]:
    """The controllers whose margins one design of ``name`` sets (the standard's gains are the
    lte's too)."""
    from hil.control.kind import controller_kind

    return controller_kind(name).rows


@dataclass
class DesignPoint:
    """One design on the loop model."""

    variables: dict  # the design space's parameters
    table: str
    values: dict  # the table fields they set
    spec: RigFile  # the rig file with them
    margins: dict  # row -> (PM deg, GM dB); the dob's fallback as "fallback"
    stable: bool


def design_point(
    spec: RigFile, axis: str, name: str, variables: dict, rows=None, points: int = 2000
) -> DesignPoint:
    """The loop model's margins and stability of one design (3.4).

    Parameters
    ----------
    spec : RigFile
        The validated rig file.
    axis : {'az', 'el'}
        The axis.
    name : str
        A controller with a design space of its own (:func:`designable`).
    variables : dict
        Values of the space's parameters (missing fixed ones take the rule's value).
    rows : sequence of str, optional
        The controllers whose margins to take (default :func:`rows_of`).
    points : int, optional
        Frequencies of the margins' grid.

    Returns
    -------
    DesignPoint
        Unstable as soon as one row is (its margins are then not computed).
    """
    from hil.control.kind import controller_kind
    from hil.control.loop_model import analyze, closed_loop_poles

    kind = controller_kind(name)
    space = space_of(name)
    v = {**space.fixed, **variables}
    table, values = space.apply(spec, axis, v)
    trial = with_values(spec, table, axis, **values)
    margins: dict = {}
    for row in rows or rows_of(name):
        if np.abs(closed_loop_poles(row, axis, trial)).max() >= 1.0 - 1e-9:  # before the margins
            return DesignPoint(v, table, values, trial, margins, False)
        a = analyze(row, axis, trial, points=points)
        if not a.stable:
            return DesignPoint(v, table, values, trial, margins, False)
        margins[row] = (a.phase_margin_deg, a.gain_margin_db)
    if kind.fallback_tuned:  # the law it falls back to, of its own gains, keeps them too
        a = analyze("standard", axis, trial, gains=kind.fallback_gains(trial, axis))
        if not a.stable:
            return DesignPoint(v, table, values, trial, margins, False)
        margins["fallback"] = (a.phase_margin_deg, a.gain_margin_db)
    return DesignPoint(v, table, values, trial, margins, True)


ZERO_DAMPING_MIN = 0.7
"""The rule's floor on the damping of a PII2's zero pair, ki / (2 sqrt(kp kv)) (our reading; the
thesis gives no zeros): a lightly damped pair notches the rate controller's gain, and with it
the dynamic stiffness, just below its frequency (a design point at 0.13, and fits of the 1 Hz
cell at 0.27 near 8.6 Hz, left the 10 Hz cells 2.7-2.9x the thesis's)."""


def zero_damping(spec: RigFile, axis: str, name: str) -> float | None:
    """The damping of the zero pair of the PII2 that ``name``'s design sets (the standard's, or
    the inner acceleration loop's outer one); None for the others.

    Parameters
    ----------
    spec : RigFile
        The validated rig file.
    axis : {'az', 'el'}
        The axis.
    name : str
        A controller with a design space.

    Returns
    -------
    float or None
        ki / (2 sqrt(kp kv)): 1 for a double real zero, above 1 for two real zeros.
    """
    from hil.control.kind import controller_kind

    return controller_kind(name).zero_damping(spec, axis)


def rule_violation(spec: RigFile, axis: str, name: str) -> float:
    """How far a design breaks the rule's hard part (:data:`ZERO_DAMPING_MIN`): 0 when it
    keeps it."""
    z = zero_damping(spec, axis, name)
    return 0.0 if z is None else max(0.0, ZERO_DAMPING_MIN - z)


def point_at(
    spec: RigFile, axis: str, name: str, names: tuple[str, ...], lo, hi, x: np.ndarray
) -> tuple[DesignPoint, float]:
    """The design at a search's point ``x`` (log values of ``names``, clipped to ``lo`` ..
    ``hi``) and how far ``x`` lies outside those bounds (the search's penalty)."""
    outside = float(np.sum(np.maximum(0, lo - x) + np.maximum(0, x - hi)))
    values = dict(zip(names, np.exp(np.clip(x, lo, hi)).tolist()))
    return design_point(spec, axis, name, values), outside


def predicted_cells(spec: RigFile, axis: str, row: str, frequencies=None) -> list[float]:
    """The loop model's Table 3.1 cells of one controller, urad
    (:func:`hil.control.loop_model.friction_error_std`)."""
    from hil.control.loop_model import friction_error_std
    from hil.thesis import FREQUENCIES_HZ

    return [1e6 * friction_error_std(row, axis, spec, f) for f in (frequencies or FREQUENCIES_HZ)]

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


_SDF = ("bandwidth_hz", "inertia_ratio", "angle_weight", "rate_weight")


def _sdf_start(table: str):
    """Start of an SDF-LQR table: its bandwidth (the radius of the Butterworth pattern,
    (q_integral / (r J^2))^(1/6)), its electronic inertia, and its angle and rate weights
    relative to the integral's at that radius (q_angle = a q_integral / w_b^2, q_rate =
    b q_integral / w_b^4)."""

    def start(spec: RigFile, axis: str) -> list[float]:
        w, J = (
            getattr(getattr(spec.controllers, table), axis),
            getattr(spec.axes, axis).inertia_kgm2,
        )
        wb = (w.q_integral / (w.r * J * J)) ** (1 / 6)
        return [
            wb / (2 * math.pi),
            max(w.inertia_ratio, 1e-3),
            max(w.q_angle * wb**2 / w.q_integral, 1e-3),
            max(w.q_rate * wb**4 / w.q_integral, 1e-3),
        ]

    return start


def _sdf_apply(table: str):
    def apply(spec: RigFile, axis: str, x: dict) -> tuple[str, dict]:
        J = getattr(spec.axes, axis).inertia_kgm2
        r = getattr(getattr(spec.controllers, table), axis).r
        wb = 2 * math.pi * x["bandwidth_hz"]
        q = wb**6 * J * J * r
        # a weight at the lower bound is the rule's zero (log space cannot hold 0)
        a = 0.0 if x.get("angle_weight", 0.0) <= 1e-3 else x["angle_weight"]
        b = 0.0 if x.get("rate_weight", 0.0) <= 1e-3 else x["rate_weight"]
        return table, {
            "q_integral": q,
            "q_angle": a * q / wb**2,
            "q_rate": b * q / wb**4,
            "inertia_ratio": x["inertia_ratio"],
        }

    return apply


def _sdf_space(table: str, others: tuple[tuple[float, ...], ...], weighted: bool) -> DesignSpace:
    """An SDF-LQR's space. ``weighted``: the tuning may weight angle and rate where the margins
    need it (preferring none); otherwise it holds them at zero (the Butterworth pattern)."""
    zero = {"angle_weight": 1e-3, "rate_weight": 1e-3}  # the lower bound: no weight
    return DesignSpace(
        _SDF,
        ((2.0, 150.0), (0.001, 3.0), (0.001, 10.0), (0.001, 10.0)),
        _sdf_start(table),
        _sdf_apply(table),
        "bandwidth_hz",
        others,
        fixed={} if weighted else {"angle_weight": 0.0, "rate_weight": 0.0},
        prefer=zero if weighted else {},
    )


_ACCEL = (
    "inertia_ratio",
    "outer_gain_scale",
    "inner_integral_hz",
    "outer_integral_scale",
    "outer_double_scale",
)
_DOB = ("q_filter_hz", "gain_scale", "integral_scale", "double_scale")
# other starting points, soft to stiff: the rig file's design may be unstable on a changed plant
# (a flat penalty Nelder-Mead cannot leave), e.g. the 1 kHz filter's gains at 5 kHz
_DOB_STARTS = ((30.0, 0.4, 1.0, 1.0), (80.0, 0.8, 1.0, 1.0), (150.0, 0.3, 1.0, 0.2))


def _dob_space(table: str) -> DesignSpace:
    """A disturbance observer's space: its Q filter, and its PII2 (the standard's scaled, its
    zeros moved: the fallback law keeps the margins whatever the standard's shape)."""
    return DesignSpace(
        _DOB,
        ((5.0, 400.0), (0.1, 5.0), (0.05, 20.0), (0.01, 20.0)),
        _table_start(table, _DOB),
        _table_apply(table),
        "gain_scale",
        _DOB_STARTS,
    )


SPACES: dict[str, DesignSpace] = {
    "standard": DesignSpace(
        ("design_hz", "integral_ratio", "double_ratio"),
        ((5.0, 150.0), (0.5, 20.0), (0.5, 60.0)),
        _standard_start,
        _standard_apply,
        "design_hz",
        ((50.0, 2.0, 3.0), (35.0, 1.5, 3.0), (40.0, 2.5, 4.0)),
        prefer={"integral_ratio": 2.5, "double_ratio": 4.0},
        scale={"design_hz": 1, "integral_ratio": 1, "double_ratio": 1},
    ),
    "accel-loop": DesignSpace(
        _ACCEL,
        ((0.01, 5.0), (0.1, 5.0), (0.1, 100.0), (0.05, 20.0), (0.05, 20.0)),
        _table_start("accel_loop", _ACCEL),
        _table_apply("accel_loop"),
        "outer_gain_scale",
        ((0.1, 1.0, 5.0, 1.0, 1.0), (1.0, 1.0, 5.0, 1.0, 1.0), (0.3, 1.0, 20.0, 1.0, 1.0)),
        prefer={"outer_gain_scale": 1.0, "outer_integral_scale": 1.0, "outer_double_scale": 1.0},
        scale={"outer_gain_scale": 1},
    ),
    "sdf-lqr": _sdf_space(
        "sdf_lqr",
        ((25.0, 0.05, 0.001, 0.001), (25.0, 0.5, 0.001, 0.001), (20.0, 0.01, 1.0, 0.001)),
        True,
    ),
    "sdf-ff": _sdf_space("sdf_ff", ((20.0, 0.05), (20.0, 0.5)), False),
    "dob": _dob_space("dob"),
    "dob-ff": _dob_space("dob_ff"),
}
"""Each designable controller's design space; the rest of its table stays as the rig file has
it. The lte has none of its own: it keeps the standard's gains (3.4.2)."""

SPACE_OF = {name: name for name in SPACES} | {"lte": "standard"}
"""The design space that sets each controller's gains."""


def rows_of(name: str) -> tuple[str, ...]:
    """The controllers whose margins one design sets: the standard's gains are the lte's too."""
    return ("standard", "lte") if name == "standard" else (name,)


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
        A controller with a design space (:data:`SPACES`).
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
    from hil.control.design import make_controller
    from hil.control.loop_model import analyze, closed_loop_poles

    space = SPACES[name]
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
    if name in ("dob", "dob-ff"):  # the scaled standard law it falls back to keeps them too
        std = make_controller(name, axis, trial, trial.loop.period_s).std
        a = analyze("standard", axis, trial, gains=std)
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
    if name == "standard":
        g = getattr(spec.controllers.standard, axis)
    elif name == "accel-loop":
        from hil.control.design import accel_loop_gains

        g = accel_loop_gains(spec, axis)
    else:
        return None
    return g.ki / (2.0 * math.sqrt(g.kp * g.kv))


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

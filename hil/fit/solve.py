"""The fit: noise variances from the runs at rest, then output-error least squares
(``scipy.optimize.least_squares``) in stages - the sweeps' parameters, the bearings', the
stiction's scan, the sweeps' again - each parameter with a 95 % interval.

Stage parameters are scaled by their start values (a viscous friction by the torque it gives
at 0.5 rad/s against the Coulomb friction); the friction is scanned first (:mod:`hil.fit.scans`).
The Jacobian is by forward differences, one column a parameter, replaying only the logs that
parameter moves (an azimuth parameter the azimuth's logs); the cost always replays every
window. The interval is the wider of the Gauss-Newton covariance s^2 (J^T J)^-1, widened by
the residuals' autocorrelation (their effective sample count), and a delete-a-group
jackknife, so a colored residual or windows that disagree do not claim more certainty than
they have (docs/fit.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

from hil.errors import ConfigError
from hil.fit.logs import FitLog
from hil.fit.parameters import BY_NAME, read_values
from hil.fit.parallel import Replays
from hil.fit.problem import Problem
from hil.fit.scans import scan_coulomb, scan_stiction
from hil.estimation.kinematics import array_noise_gain
from hil.units import rad2_to_deg2

SWEEP_STAGE = (
    "az.inertia", "az.mode_hz", "az.mode_damping", "el.inertia", "el.mode_hz",
    "el.mode_damping", "gyro_delay", "accel_delay",
)  # fmt: skip
BEARING_STAGE = ("az.coulomb", "az.viscous", "el.coulomb", "el.viscous", "el.unbalance")
"""The bearings' least-squares stage; the friction is scanned first (:mod:`hil.fit.scans`)."""
# forward-difference steps, in units of a parameter's scale: the stick-slip model's cost is a
# staircase (a break-away moves by whole substeps), so steps are a few of its stairs wide
# (docs/fit.md: 0.3 % stalled the optimizer at twice the true plant's residual; on the sweeps
# 1 % stopped at 2.0, 3 % at 1.29 against 1.17 at the true plant)
BEARING_FD_STEP = 1e-2
SWEEP_FD_STEP = 3e-2
VISCOUS_SCALE_RADPS = 0.5  # a viscous term is scaled as the torque it gives at this rate
MAX_ITERATIONS = 12


@dataclass
class Estimate:
    name: str
    start: float
    value: float
    low: float
    high: float
    source: str  # what gave it: the logs' kinds


@dataclass
class FitOutcome:
    estimates: dict[str, Estimate]
    data: dict  # the fitted rig file's data
    skipped: list[str]  # logs left out, and why
    evaluations: int
    rms_start: float
    rms_end: float

    def table(self) -> list[tuple[str, str, float, float, float, float, str]]:
        """(name, unit, start, fitted, low, high, logs) per parameter, in its unit for people
        (the CLI's table, the fitted file's header and the report's share it)."""
        out = []
        for name, e in self.estimates.items():
            p = BY_NAME[name]
            s = p.scale
            out.append((name, p.unit, e.start * s, e.value * s, e.low * s, e.high * s, e.source))
        return out


def noise_estimates(logs: list[FitLog], spec) -> dict[str, Estimate]:
    """The gyro and array noise variances from the logs at rest (3.2.1): the pooled variance of
    each signal about its mean, the array's through its geometry; chi-square intervals."""
    rest = [log for log in logs if log.procedure == "noise"]
    g = np.concatenate([lg.gyro_dps - lg.gyro_dps.mean(axis=0) for lg in rest])
    scale = np.array([c.scale_v_per_mps2 for c in spec.accelerometers.channels])
    a = np.concatenate([(lg.accel_v - lg.accel_v.mean(axis=0)) / scale for lg in rest])
    out = {}
    lsb = 0.0
    if getattr(spec, "serial", None) is not None:
        lsb = spec.serial.frame.gyro_lsb_dps
    pl = spec.plant
    for name, var, dof, start in (
        ("gyro_noise", float(np.mean(g**2)) - lsb * lsb / 12, g.size - g.shape[1] * len(rest),
         pl.gyro_noise_var_dps2),
        ("array_noise", rad2_to_deg2(float(np.mean(a**2)) * array_noise_gain(spec.accelerometers)),
         a.size - a.shape[1] * len(rest), pl.array_noise_var_dps2),
    ):  # fmt: skip
        lo = var * dof / stats.chi2.ppf(0.975, dof)
        hi = var * dof / stats.chi2.ppf(0.025, dof)
        out[name] = Estimate(name, start, var, lo, hi, "noise run")
    return out


def depends(name: str, log: FitLog) -> bool:
    """Whether ``name`` moves this log's residuals enough to count in its Jacobian column."""
    axis = name.split(".")[0]
    if axis in ("az", "el"):
        return log.axis == axis
    return log.procedure == "sweep"  # the delays


class Stage:
    """One least-squares problem over ``names`` on the logs they move."""

    def __init__(
        self,
        problem: Problem,
        names: tuple[str, ...],
        fixed: dict[str, float],
        procedures,
        replays: Replays | None = None,
        fd_step: float = BEARING_FD_STEP,
    ):
        self.problem, self.names, self.fixed = problem, names, dict(fixed)
        self.fd_step = fd_step
        self.replays = replays or Replays(problem, 1)
        self.items = [i for i, (a, _) in enumerate(problem.items) if a.log.procedure in procedures]
        self.roles = ROLES
        start = {n: fixed[n] for n in names}
        self.scale = np.array([self._scale(n, start) for n in names])
        self.x0 = np.array([start[n] for n in names]) / self.scale
        self._cache: dict[bytes, list[np.ndarray]] = {}

    def _scale(self, n: str, v: dict[str, float]) -> float:
        axis = n.split(".")[0]
        if n.endswith(".viscous"):
            return max(self.fixed[f"{axis}.coulomb"], 1e-4) / VISCOUS_SCALE_RADPS
        if n.endswith(".unbalance"):
            return max(abs(v[n]), 1e-3)
        return max(abs(v[n]), 1e-9)

    def values(self, x: np.ndarray) -> dict[str, float]:
        out = dict(self.fixed)
        out.update(zip(self.names, (float(v) for v in x * self.scale)))
        return out

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.array([BY_NAME[n].lower for n in self.names]) / self.scale
        hi = np.array([BY_NAME[n].upper for n in self.names]) / self.scale
        return lo, hi

    def parts(self, x: np.ndarray) -> list[np.ndarray]:
        """Residuals per log at x."""
        v = self.values(x)
        return self.replays.run([(v, i, None, self.roles) for i in self.items])

    def groups(self, blocks: int = 4) -> list[np.ndarray]:
        """Row indices of the residual vector by quarter-window (every channel of it)."""
        out, start = [], 0
        for i in self.items:
            for w in self.problem.items[i][1]:
                if w.role not in self.roles:
                    continue
                n = w.k1 - w.kc
                channels = 15 + (2 if w.encoder else 0)
                edges = np.linspace(0, n, blocks + 1).astype(int)
                for b in range(blocks):
                    rows = [
                        start + c * n + np.arange(edges[b], edges[b + 1]) for c in range(channels)
                    ]
                    out.append(np.concatenate(rows))
                start += channels * n
        return out

    def fun(self, x: np.ndarray) -> np.ndarray:
        parts = self.parts(x)
        self._cache = {x.tobytes(): parts}
        return np.concatenate(parts)

    def jac(self, x: np.ndarray) -> np.ndarray:
        base = self._cache.get(x.tobytes()) or self.parts(x)
        r0 = np.concatenate(base)
        J = np.empty((r0.size, len(self.names)))
        hi = self.bounds()[1]
        tasks, where, steps = [], [], []
        for j, n in enumerate(self.names):
            h = self.fd_step * max(1.0, abs(x[j]))
            if x[j] + h > hi[j]:
                h = -h
            xj = x.copy()
            xj[j] += h
            vj = self.values(xj)
            steps.append(h)
            for k, i in enumerate(self.items):
                if depends(n, self.problem.items[i][0].log):
                    tasks.append((vj, i, None, self.roles))
                    where.append((j, k))
        results = self.replays.run(tasks)  # every column's replays side by side
        columns: dict[int, list[np.ndarray]] = {j: list(base) for j in range(len(self.names))}
        for (j, k), r in zip(where, results):
            columns[j][k] = r
        for j, h in enumerate(steps):
            J[:, j] = (np.concatenate(columns[j]) - r0) / h
        return J


def solve_stage(
    stage: Stage,
    progress: Callable[[str], None] | None,
    label: str,
    max_iterations: int,
    x_scale: str | float = "jac",
) -> tuple[dict[str, float], optimize.OptimizeResult]:
    def fun(x):
        r = stage.fun(x)
        if progress is not None:
            progress(
                f"{label}: evaluation {stage.problem.evaluations}, rms {math.sqrt(np.mean(r * r)):.3f}"
            )
        return r

    lo, hi = stage.bounds()
    x0 = np.clip(stage.x0, lo, hi)
    res = optimize.least_squares(
        fun, x0, jac=stage.jac, bounds=(lo, hi), method="trf", x_scale=x_scale,
        ftol=1e-6, xtol=1e-6, gtol=1e-8, max_nfev=max_iterations,
    )  # fmt: skip
    return stage.values(res.x), res


def intervals(stage: Stage, res: optimize.OptimizeResult) -> dict[str, tuple[float, float]]:
    """95 % intervals of the stage's parameters (SI): the wider of the Gauss-Newton covariance
    (widened by the residuals' autocorrelation) and a linearized delete-a-group jackknife over
    quarter-windows, which sees what the noise does not - windows that disagree (model error)."""
    J, r = res.jac, res.fun
    m, n = J.shape
    s2 = float(r @ r) / max(m - n, 1)
    inflation = _autocorrelation_factor(r)
    cov = np.linalg.pinv(J.T @ J) * s2 * inflation
    half = 1.96 * np.sqrt(np.clip(np.diag(cov), 0, None))
    half = np.maximum(half, _jackknife_half_width(J, r, stage.groups()))
    half[~(np.abs(J).sum(axis=0) > 0)] = np.inf  # a parameter the residuals do not see
    vals = stage.values(res.x)
    out = {}
    for j, name in enumerate(stage.names):
        w = half[j] * stage.scale[j]
        out[name] = (vals[name] - w, vals[name] + w)
    return out


def _jackknife_half_width(J: np.ndarray, r: np.ndarray, groups: list[np.ndarray]) -> np.ndarray:
    """The 95 % half-width of each parameter from the one-step Gauss-Newton refits without each
    group of residuals (a group: a quarter of one window, every channel)."""
    A = J.T @ J
    g = J.T @ r
    deltas = []
    for idx in groups:
        Jg, rg = J[idx], r[idx]
        deltas.append(np.linalg.pinv(A - Jg.T @ Jg) @ (g - Jg.T @ rg))
    G = len(deltas)
    if G < 3:
        return np.zeros(J.shape[1])
    d = np.array(deltas)
    var = (G - 1) / G * np.sum((d - d.mean(axis=0)) ** 2, axis=0)
    return float(stats.t.ppf(0.975, G - 1)) * np.sqrt(var)


def _autocorrelation_factor(r: np.ndarray, lags: int = 60) -> float:
    """1 + 2 sum of the residual's positive autocorrelations: how many residuals count as one."""
    x = r - r.mean()
    v = float(x @ x)
    if v == 0:
        return 1.0
    rho = [float(x[:-k] @ x[k:]) / v for k in range(1, lags + 1)]
    return 1.0 + 2.0 * sum(max(0.0, p) for p in rho)


def identifying_runs(name: str) -> tuple[tuple[str, ...], bool, str]:
    """(the procedures that identify ``name``, whether on its own axis only, the commands that
    record them) - what the bring-up guide's runs each identify."""
    axis = name.split(".")[0]
    if name in ("gyro_noise", "array_noise"):
        return ("noise",), False, "a noise run at rest (`hil identify noise --log ...`)"
    if name in ("gyro_delay", "accel_delay"):
        return ("sweep",), False, "a torque sweep (`hil identify sweep --axis az --log ...`)"
    if name.endswith(("inertia", "mode_hz", "mode_damping")):
        return ("sweep",), True, f"a torque sweep (`hil identify sweep --axis {axis} --log ...`)"
    if name.endswith(("coulomb", "unbalance", "stiction")):
        return (
            ("friction",),
            True,
            (
                f"a friction run (`hil identify friction --axis {axis} --log ...`, its break-away "
                "ramp and constant-rate legs)"
            ),
        )
    return (
        ("friction",),
        True,
        f"a friction run (`hil identify friction --axis {axis} --log ...`: its legs at two rates)",
    )


def check_excitation(logs: list[FitLog], names: tuple[str, ...]) -> None:
    """Refuse (ConfigError) a fit whose logs cannot identify a parameter, naming it and the
    run that would."""
    for name in names:
        procs, own_axis, run = identifying_runs(name)
        axis = name.split(".")[0]
        ok = all(
            any(
                lg.procedure == p and (not own_axis or lg.axis == axis) and _moves(lg)
                for lg in logs
            )
            for p in procs
        )
        if not ok:
            raise ConfigError(
                "hil fit", [f"too little excitation to identify {name}: the logs hold no {run}"]
            )


SATURATED_FRACTION = 0.02


def saturated(log: FitLog, spec) -> float:
    """The fraction of a log's ticks whose commands sit at the drive's output limit."""
    limits = np.array([spec.axes.az.output_limit_v, spec.axes.el.output_limit_v])
    return float((np.abs(log.volts) >= 0.999 * limits).any(axis=1).mean())


def usable(logs: list[FitLog], spec) -> tuple[list[FitLog], list[str]]:
    """The logs to fit and why the others are left out. A log whose commands sit at the output
    limit in more than 2 % of its ticks is an oscillation or a motion beyond the drive: the
    clipped torque says nothing about the plant's friction or modes. A stabilization run like
    that (a design unstable on this plant) is left out and named; an identification run is
    refused (ConfigError): its amplitude or the rig file's drive is wrong."""
    keep, skipped = [], []
    for log in logs:
        frac = saturated(log, spec)
        if frac <= SATURATED_FRACTION:
            keep.append(log)
            continue
        why = (
            f"the commands sit at the output limit in {100 * frac:.0f} % of the ticks (an "
            "oscillation, or a motion beyond the drive)"
        )
        if log.procedure != "run":
            raise ConfigError(
                log.path,
                [
                    f"{why}: not a log to fit (allowed: <= {100 * SATURATED_FRACTION:.0f} %; a "
                    "sweep with a smaller --amplitude, the drive's gain and limit in the rig file)"
                ],
            )
        skipped.append(f"{log.path.name}: {why}")
    return keep, skipped


def check_identified(estimates: dict[str, Estimate]) -> None:
    """Refuse (ConfigError) a fit that left a parameter unidentified: an interval wider than
    half its value (a viscous friction: than half the Coulomb friction at 0.5 rad/s), naming it,
    the logs it came from and the run that would identify it."""
    for name, e in estimates.items():
        half = 0.5 * (e.high - e.low)
        if name.endswith(".viscous"):
            coulomb = estimates[name.replace("viscous", "coulomb")].value
            wide = not half * VISCOUS_SCALE_RADPS <= 0.5 * coulomb
            what = f"+-{half:.3g} N m s/rad"
        else:
            wide = not half <= 0.5 * abs(e.value)
            what = f"+-{100 * half / abs(e.value):.0f} %" if e.value else "unbounded"
        if wide:
            run = identifying_runs(name)[2]
            raise ConfigError(
                "hil fit",
                [
                    f"too little excitation to identify {name}: its 95 % interval is {what} "
                    f"from {e.source or 'the logs'}; record {run} with more motion"
                ],
            )


def _moves(log: FitLog) -> bool:
    """A log that excites something: commands of more than 0.05 V, or the base moving."""
    if log.procedure == "noise":
        return True
    i = 0 if log.axis == "az" else 1
    return bool(np.ptp(log.volts[:, i]) > 0.05) or log.moving_base


def start_values(data: dict) -> dict[str, float]:
    names = tuple(BY_NAME)
    return dict(zip(names, read_values(data, names)))


ROLES = ("sweep", "legs", "run")  # the windows a least-squares stage counts (not the ramps)
SWEEPS = ("sweep",)
BEARING_RUNS = ("friction", "run")


PLAN: tuple[tuple[str, tuple[str, ...], tuple[str, ...], int, str | float], ...] = (
    ("friction scans", (), (), 0, 1.0),
    ("bearings", BEARING_STAGE, BEARING_RUNS, MAX_ITERATIONS, 1.0),
    ("stiction scan", (), (), 0, 1.0),
    ("sweeps", SWEEP_STAGE, SWEEPS, MAX_ITERATIONS + 4, "jac"),
)
"""The fit's steps (docs/fit.md): the friction scans on the identification's start values, the
bearings' least squares, the stiction scanned again on them, the sweeps' least squares with the
bearings fitted. (label, parameters, the logs' procedures, iterations, x_scale)."""


def fit(
    data: dict, source: str, spec, logs: list[FitLog], progress=None, workers: int = 2
) -> FitOutcome:
    """All parameters from the logs: the noise at rest, then :data:`PLAN` on the others, each
    parameter with its interval; ``workers`` processes replay side by side."""
    logs, skipped = usable(logs, spec)
    check_excitation(logs, tuple(BY_NAME))
    from hil.fit.start import identified_starts

    values = identified_starts(logs, spec, start_values(data))
    start = dict(values)
    noise = noise_estimates(logs, spec)
    values.update({n: e.value for n, e in noise.items()})
    rest = [lg for lg in logs if lg.procedure == "noise"]
    sigma_accel = float(np.sqrt(np.mean([np.var(lg.accel_v, axis=0).mean() for lg in rest])))
    problem = Problem(data, source, [lg for lg in logs if lg.procedure != "noise"],
                      (math.sqrt(values["gyro_noise"]), sigma_accel))  # fmt: skip
    rms0 = math.sqrt(float(np.mean(problem.residuals(values) ** 2)))
    found: dict[str, tuple[float, float]] = {}
    replays = Replays(problem, workers)
    try:
        for label, names, procs, iters, x_scale in PLAN:
            if not names:
                _friction_scans(replays, values, found, label == "friction scans", progress)
                continue
            step = SWEEP_FD_STEP if procs == SWEEPS else BEARING_FD_STEP
            stage = Stage(problem, names, values, procs, replays, step)
            values, res = solve_stage(stage, progress, label, iters, x_scale)
            found.update(intervals(stage, res))
    finally:
        replays.close()
    rms1 = math.sqrt(float(np.mean(problem.residuals(values) ** 2)))
    estimates = {
        n: Estimate(n, start[n], values[n], found[n][0], found[n][1], _source(n, logs))
        for n in found
    }
    estimates.update(noise)
    check_identified(estimates)
    return FitOutcome(estimates, problem.data_for(values), skipped, problem.evaluations, rms0, rms1)


def _friction_scans(replays, values, found, coulomb: bool, progress) -> None:
    """Per axis the Coulomb friction's scan (``coulomb``) and the stiction's, into ``values``;
    the stiction's interval into ``found``."""
    for axis in ("az", "el"):
        if progress is not None:
            progress(f"friction {axis}: scanning the legs and the break-away")
        if coulomb:
            values[f"{axis}.coulomb"] = scan_coulomb(replays, values, axis)
        fs, lo, hi = scan_stiction(replays, values, axis, _autocorrelation_factor)
        values[f"{axis}.stiction"] = fs
        found[f"{axis}.stiction"] = (lo, hi)


def _source(name: str, logs: list[FitLog]) -> str:
    used = [
        lg.path.name
        for lg in logs
        if lg.procedure != "noise"
        and (depends(name, lg) if name.split(".")[0] in ("az", "el") else lg.procedure == "sweep")
    ]
    return ", ".join(sorted(set(used)))

"""Sweep campaigns: a campaign's runs repeated over samples of uncertain rig parameters.

A campaign file's ``[sweep]`` table draws ``samples`` parameter sets (``random``, or the
quasi-random ``sobol`` / ``lhs`` designs of :mod:`scipy.stats.qmc`) from one seed; each
``[[sweep.parameter]]`` names one or more rig-file paths that share a draw
(``axes.az.coulomb_friction_nm``, ``plant.gyro_delay_s``, ``controllers.standard.az.kp``, ...)
and its distribution: ``normal`` (mean, std), ``uniform`` (low, high), ``lognormal`` (mu, sigma
of the logarithm), ``scale`` (a factor between low and high applied to the rig's own value,
element by element for a list such as an inertia tensor) or ``choice`` (values), optionally
rounded to a ``step`` (delays must be whole plant substeps).

A sample's rig is the campaign's rig file with the values set in its TOML (comments kept, no
file written) and validated again: a sample that puts a field outside its allowed range is
*rejected* with the validator's message, not run. The same seed gives the same samples, hence
the same jobs and, on the deterministic software plant, the same results on any executor.
"""

from __future__ import annotations

import warnings
from typing import Annotated, Any, Literal

import numpy as np
import tomlkit
from pydantic import Field, model_validator

from hil import portable_math as pm
from hil.config.model import StrictModel
from hil.config.rigfile import LoadedRig, RigFile
from hil.config.validation import validate

Value = float | int | bool | str


LOGNORMAL_Z = 7.1
LOGNORMAL_MAX_EXPONENT = 700.0
MIN_STEP = 1e-12


def _kind(v: Value) -> str:
    return "boolean" if isinstance(v, bool) else "string" if isinstance(v, str) else "number"


class SweepParameter(StrictModel):
    """One uncertain quantity: the rig-file path(s) it sets and its distribution."""

    path: Annotated[str, Field(min_length=1)] | Annotated[list[str], Field(min_length=1)]
    distribution: Literal["normal", "uniform", "lognormal", "scale", "choice"]
    mean: float | None = None
    std: float | None = None
    low: float | None = None
    high: float | None = None
    mu: float | None = None
    sigma: float | None = None
    values: Annotated[list[Value], Field(min_length=1)] | None = None
    step: Annotated[float, Field(gt=0)] | None = None
    name: Annotated[str, Field(min_length=1)] | None = None

    @property
    def paths(self) -> list[str]:
        return [self.path] if isinstance(self.path, str) else list(self.path)

    @property
    def label(self) -> str:
        return self.name or self.paths[0]

    @model_validator(mode="after")
    def _fields_of_distribution(self) -> SweepParameter:
        need = {
            "normal": ("mean", "std"),
            "uniform": ("low", "high"),
            "lognormal": ("mu", "sigma"),
            "scale": ("low", "high"),
            "choice": ("values",),
        }[self.distribution]
        missing = [k for k in need if getattr(self, k) is None]
        if missing:
            raise ValueError(
                f"a {self.distribution} parameter needs {', '.join(missing)} "
                f"(allowed fields: {', '.join(need)})"
            )
        extra = [
            k
            for k in ("mean", "std", "low", "high", "mu", "sigma", "values")
            if k not in need and getattr(self, k) is not None
        ]
        if extra:
            raise ValueError(
                f"{', '.join(extra)} not used by a {self.distribution} parameter "
                f"(allowed fields: {', '.join(need)})"
            )
        for k in ("std", "sigma"):
            v = getattr(self, k)
            if v is not None and v <= 0:
                raise ValueError(f"{k} = {v} (allowed: > 0)")
        if self.low is not None and self.high is not None and self.low > self.high:
            raise ValueError(f"low = {self.low} is above high = {self.high} (allowed: low <= high)")
        if self.distribution == "scale" and self.low is not None and self.low < 0:
            raise ValueError(f"low = {self.low}: a scale factor (allowed: >= 0)")
        if self.mu is not None and self.sigma is not None:
            # the sampled quantiles stay in (1e-12, 1 - 1e-12): z within +-7.04
            top = self.mu + LOGNORMAL_Z * self.sigma
            if top > LOGNORMAL_MAX_EXPONENT:
                raise ValueError(
                    f"mu = {self.mu}, sigma = {self.sigma}: exp(mu + {LOGNORMAL_Z} sigma) = "
                    f"exp({top:.4g}) is beyond a float (allowed: mu + {LOGNORMAL_Z} sigma "
                    f"<= {LOGNORMAL_MAX_EXPONENT})"
                )
        if self.step is not None and self.step < MIN_STEP:
            raise ValueError(
                f"step = {self.step} (allowed: >= {MIN_STEP:g}: values are rounded to 12 decimals)"
            )
        if self.values is not None:
            kinds = {_kind(v) for v in self.values}
            if len(kinds) > 1:
                raise ValueError(
                    f"values = {list(self.values)!r}: mixed kinds ({', '.join(sorted(kinds))}; "
                    "allowed: all numbers, all booleans or all strings)"
                )
        return self


class SweepSpec(StrictModel):
    """The ``[sweep]`` table of a campaign file."""

    samples: Annotated[int, Field(ge=1, le=1_000_000)]
    seed: Annotated[int, Field(ge=0)] = 0
    method: Literal["random", "sobol", "lhs"] = "random"
    spec_urad: (
        Annotated[float, Field(gt=0)]
        | dict[
            Literal["az", "el"],
            Annotated[float, Field(gt=0)] | dict[str, Annotated[float, Field(gt=0)]],
        ]
        | None
    ) = None  # the stabilization error a sample must meet: one number, per axis, or per profile
    parameter: Annotated[list[SweepParameter], Field(min_length=1)]

    @model_validator(mode="after")
    def _distinct_paths(self) -> SweepSpec:
        seen: dict[str, int] = {}
        for i, p in enumerate(self.parameter):
            for path in p.paths:
                if path in seen:
                    raise ValueError(
                        f"parameter.{i}: path {path!r} is already set by parameter.{seen[path]}"
                    )
                seen[path] = i
        labels = [p.label for p in self.parameter]
        dupes = sorted({x for x in labels if labels.count(x) > 1})
        if dupes:
            raise ValueError(f"parameter names used twice: {', '.join(dupes)} (set `name`)")
        return self


def unit_samples(sweep: SweepSpec) -> np.ndarray:
    """(samples, parameters) points in [0, 1): the design the method names, from the seed."""
    n, d = sweep.samples, len(sweep.parameter)
    if sweep.method == "random":
        return np.random.default_rng(sweep.seed).random((n, d))
    from scipy.stats import qmc

    engine = (
        qmc.Sobol(d, scramble=True, seed=sweep.seed)
        if sweep.method == "sobol"
        else qmc.LatinHypercube(d, seed=sweep.seed)
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Sobol's balance warning for n not a power of two
        return engine.random(n)


def _quantile(p: SweepParameter, u: float, base: Any) -> Any:
    """The parameter's value at quantile u (inverse CDF), ``base`` the rig's value (for scale)."""
    from scipy import stats

    u = min(max(u, 1e-12), 1 - 1e-12)  # the open interval: finite normal quantiles
    if p.distribution == "choice":
        assert p.values is not None
        return p.values[min(int(u * len(p.values)), len(p.values) - 1)]
    if p.distribution == "normal":
        v: Any = float(stats.norm.ppf(u, p.mean, p.std))
    elif p.distribution == "uniform":
        assert p.low is not None and p.high is not None
        v = p.low + u * (p.high - p.low)
    elif p.distribution == "lognormal":
        assert p.mu is not None and p.sigma is not None
        v = float(pm.exp(p.mu + p.sigma * stats.norm.ppf(u)))
    else:
        assert p.low is not None and p.high is not None
        factor = p.low + u * (p.high - p.low)
        v = _scaled(base, factor)
    return _stepped(v, p.step)


def _scaled(base: Any, factor: float) -> Any:
    if isinstance(base, list):
        return [_scaled(b, factor) for b in base]
    return float(base) * factor


def _stepped(v: Any, step: float | None) -> Any:
    if step is None:
        return v
    if isinstance(v, list):
        return [_stepped(x, step) for x in v]
    q = v / step
    if not abs(q) < 2.0**52:  # a float that large is a multiple of step to its last digit
        return v
    return float(round(round(q) * step, 12))


def _get(data: Any, parts: list[str]) -> Any:
    for part in parts:
        if isinstance(data, list):
            data = data[int(part)]
        else:
            data = data[part]
    return data


def rig_value(spec: RigFile, path: str) -> Any:
    """The validated rig's value at a dotted path (``axes.az.inertia_kgm2``, ``plant.azimuth.
    inertia_kgm2.2.2``); KeyError / IndexError / ValueError when there is no such field."""
    value = _get(spec.model_dump(), path.split("."))
    if isinstance(value, dict):
        raise KeyError(path)  # a table, not a field
    return value


def check_paths(sweep: SweepSpec, spec: RigFile) -> list[str]:
    """Problems with the sweep's paths on this rig (unknown field, a table, a value that cannot
    be scaled), as ``field `sweep.parameter.I.path` ...`` messages."""
    problems = []
    for i, p in enumerate(sweep.parameter):
        for path in p.paths:
            where = f"field `sweep.parameter.{i}.path` = {path!r}"
            try:
                base = rig_value(spec, path)
            except (KeyError, IndexError, ValueError, TypeError):
                problems.append(
                    f"{where}: no such field in the rig file (allowed: a dotted path to a "
                    "value, e.g. axes.az.inertia_kgm2)"
                )
                continue
            if p.distribution == "scale" and not _numeric(base):
                problems.append(
                    f"{where}: the rig's value {base!r} cannot be scaled (allowed: numbers)"
                )
    return problems


def _numeric(v: Any) -> bool:
    if isinstance(v, list):
        return bool(v) and all(_numeric(x) for x in v)
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def sample_values(sweep: SweepSpec, spec: RigFile) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """Per sample: ({path: value} for every path of every parameter, {parameter label: its
    draw}); the draw is the factor of a ``scale`` parameter, else the value (the number a
    sensitivity ranking correlates with the metric)."""
    u = unit_samples(sweep)
    out = []
    for k in range(sweep.samples):
        values: dict[str, Any] = {}
        draws: dict[str, Any] = {}
        for j, p in enumerate(sweep.parameter):
            uk = float(u[k, j])
            for path in p.paths:
                values[path] = _quantile(p, uk, rig_value(spec, path))
            draws[p.label] = _quantile(p.model_copy(update={"step": None}), uk, 1.0)
            if p.distribution != "scale":
                draws[p.label] = values[p.paths[0]]
        out.append((values, draws))
    return out


def _set(doc: Any, parts: list[str], value: Any) -> None:
    node = doc
    for part in parts[:-1]:
        if isinstance(node, list):
            node = node[int(part)]
            continue
        if part not in node:
            node[part] = tomlkit.table()
        node = node[part]
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def overridden_rig(rig: LoadedRig, overrides: dict[str, Any] | tuple) -> LoadedRig:
    """The rig with the values set in its TOML text and validated again (ConfigError naming the
    rig file and the field when a value is outside its allowed range). No file is written."""
    doc = tomlkit.parse(rig.text)
    items = overrides.items() if isinstance(overrides, dict) else overrides
    for path, value in items:
        _set(doc, path.split("."), thawed(value))
    text = tomlkit.dumps(doc)
    import tomllib

    spec = validate(RigFile, tomllib.loads(text), rig.path)
    return LoadedRig(rig.path, spec, text)


def rejection_fast(spec: RigFile, overrides: dict[str, Any]) -> str | None:
    """Why a sample cannot run (the validator's messages), or None: checked on the validated
    rig's data, not its text (no TOML round trip: the client checks every sample of a large
    sweep before any run; the worker builds the sample's rig with :func:`overridden_rig`)."""
    import pydantic

    data = spec.model_dump(exclude_none=True)
    for path, value in overrides.items():
        _set(data, path.split("."), thawed(value))
    try:
        RigFile.model_validate(data)
    except pydantic.ValidationError as exc:
        from hil.config.validation import describe_errors

        return "; ".join(describe_errors(RigFile, exc))
    return None


def thawed(v: Any) -> Any:
    """A set value as TOML and JSON take it: tuples (how a run keeps it, hashable) as lists."""
    return [thawed(x) for x in v] if isinstance(v, (list, tuple)) else v


def frozen(v: Any) -> Any:
    """A set value as a run keeps it (hashable): lists as tuples."""
    return tuple(frozen(x) for x in v) if isinstance(v, list) else v

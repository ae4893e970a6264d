"""The fitted rig file: the start rig file's text with the fitted values set (its comments
kept, tomlkit), each changed field commented with its interval, and a header naming the logs."""

from __future__ import annotations

import datetime as _dt
import tomllib
from pathlib import Path

import tomlkit

from hil.config.rigfile import RigFile
from hil.config.validation import validate
from hil.fit.parameters import BY_NAME
from hil.fit.solve import FitOutcome

# the rig-file fields a fit writes: (path, the parameter whose interval is its comment)
FIELDS = (
    *[(("axes", a, f), f"{a}.{p}") for a in ("az", "el") for f, p in (
        ("inertia_kgm2", "inertia"), ("coulomb_friction_nm", "coulomb"),
        ("stiction_nm", "stiction"), ("viscous_friction_nms_per_rad", "viscous"))],
    (("plant", "azimuth", "inertia_kgm2", 2, 2), "az.inertia"),
    (("plant", "azimuth", "stiffness_nm_per_rad"), "az.mode_hz"),
    (("plant", "azimuth", "damping_nms_per_rad"), "az.mode_damping"),
    (("plant", "elevation", "inertia_kgm2", 1, 1), "el.inertia"),
    (("plant", "elevation", "stiffness_nm_per_rad"), "el.mode_hz"),
    (("plant", "elevation", "damping_nms_per_rad"), "el.mode_damping"),
    (("plant", "elevation", "cog_m", 2), "el.unbalance"),
    (("plant", "gyro_delay_s"), "gyro_delay"),
    (("plant", "accel_delay_s"), "accel_delay"),
    (("plant", "gyro_noise_var_dps2"), "gyro_noise"),
    (("plant", "array_noise_var_dps2"), "array_noise"),
)  # fmt: skip


def _get(node, path):
    for k in path:
        node = node[k]
    return node


def _round(v: float) -> float:
    return float(f"{v:.6g}")


def fitted_text(start_text: str, outcome: FitOutcome, logs: list[Path], rig_path: Path) -> str:
    doc = tomlkit.parse(start_text)
    for path, name in FIELDS:
        value = _round(float(_get(outcome.data, path)))
        parent = _get(doc, path[:-1])
        key = path[-1]
        parent[key] = value  # (viscous_friction_nms_per_rad is added where it is missing)
        e = outcome.estimates.get(name)
        if isinstance(key, str) and e is not None:
            p = BY_NAME[name]
            parent[key].comment(
                f"fitted: {name} {e.value * p.scale:.5g} {p.unit}, 95 % "
                f"[{e.low * p.scale:.5g}, {e.high * p.scale:.5g}] (start {e.start * p.scale:.5g})"
            )
    doc["name"] = f"{doc.get('name', 'rig')} (fitted)"
    header = _header(outcome, logs, rig_path)
    text = header + tomlkit.dumps(doc)
    validate(RigFile, tomllib.loads(text), "fitted rig file")  # what we write loads
    return text


def _header(outcome: FitOutcome, logs: list[Path], rig_path: Path) -> str:
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"# Fitted by `hil fit` on {stamp}, starting from {rig_path}, on the logs:",
        *[f"#   {p}" for p in logs],
        f"# Residual rms (units of the noise) {outcome.rms_start:.3f} at the start, "
        f"{outcome.rms_end:.3f} fitted; {outcome.evaluations} plant replays.",
        *[f"# Not used: {why}" for why in outcome.skipped],
        "# parameter          unit          start        fitted    95 % interval",
    ]
    for name, unit, start, value, low, high, source in outcome.table():
        lines.append(
            f"#   {name:<16} {unit:<12} {start:>10.5g} {value:>12.5g}    "
            f"[{low:.5g}, {high:.5g}]  from {source}"
        )
    return "\n".join(lines) + "\n\n"


def write_fitted(out: Path, text: str) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(out)

"""The logs a fit reads, as a bench records them: raw signals, the commands written, the base
motion commanded. Never the software plant's truth columns, never the rig file the log embeds
(on a bench that file is the user's guess; in a simulated log it is the answer)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hil.errors import ConfigError
from hil.identify.procedure_log import AT_REST, PROCEDURES
from hil.record import layout as R
from hil.record.mcap_read import read_run
from hil.record.mcap_write import PARTIAL_SUFFIX

RAW = ("t", "accel_v", "gyro_dps", "encoder_counts", "az_command_v", "el_command_v", "status")


@dataclass
class FitLog:
    """One log's recorded signals (n ticks) and what the run was."""

    path: Path
    procedure: str  # noise | sweep | friction | run (a stabilization run)
    axis: str
    controller: str
    profile_json: str  # the commanded base motion (at rest for a procedure)
    settings: dict  # a procedure's settings (its metadata run.procedure_json)
    seed: int
    settle_s: float
    t: np.ndarray
    volts: np.ndarray  # (n, 2) the commands written, V
    accel_v: np.ndarray  # (n, 12)
    gyro_dps: np.ndarray  # (n, 3)
    encoder: np.ndarray  # (n, 2) counts
    stabilization_error: np.ndarray  # (n,) the loop's own figure on the run's axis, rad

    @property
    def label(self) -> str:
        what = self.procedure if self.procedure != "run" else f"run {self.controller}"
        return f"{self.path.name} ({what} {self.axis})"

    @property
    def moving_base(self) -> bool:
        return json.loads(self.profile_json).get("kind") != AT_REST

    def sweep_segments(self) -> list[tuple[int, int, int, float]]:
        """A sweep log's stepped frequencies as its procedure ran them (start, measuring from,
        end, Hz), those the log holds whole."""
        from hil.identify.procedures import sweep_frequencies, sweep_segments

        s = self.settings
        freqs = sweep_frequencies(
            s.get("f_lo_hz", 5.0), s.get("f_hi_hz", 200.0), s.get("points", 120)
        )
        segs = sweep_segments(freqs, float(self.t[1] - self.t[0]))
        return [sg for sg in segs if sg[2] <= len(self.t)]

    @property
    def start_s(self) -> float:
        """When the base started moving: the loop's first tick (after zeroing at rest)."""
        return float(self.t[0])


def load_fit_log(path: Path, rig_kind: str, rate_hz: float) -> FitLog:
    """A log of the rig being fitted; :class:`ConfigError` (one line) for a log of another rig
    kind, one without raw signals, a truncated or unfinished one (``hil salvage``)."""
    path = Path(path)
    if path.name.endswith(PARTIAL_SUFFIX):
        raise ConfigError(
            path, ["an unfinished log (the run was killed): `hil salvage` it first, then fit that"]
        )
    if not path.is_file():
        raise ConfigError(path, ["no such log file"])
    topics, meta = read_run(path)
    run = meta.get("run")
    if run is None or "rig_kind" not in run:
        raise ConfigError(path, ["no `run` metadata with a rig_kind (not a hil run log)"])
    if run["rig_kind"] != rig_kind:
        raise ConfigError(
            path,
            [
                f"recorded on a {run['rig_kind']!r} rig; --rig is a {rig_kind!r} rig (allowed: "
                "logs of the rig being fitted)"
            ],
        )
    ticks = topics.get(R.TICK_TOPIC)
    names = set(ticks.dtype.names or ()) if ticks is not None else set()
    missing = [f for f in RAW if f not in names]
    if ticks is None or len(ticks) < 100 or missing:
        why = (
            f"no {', '.join(missing)}" if missing else f"{0 if ticks is None else len(ticks)} ticks"
        )
        raise ConfigError(
            path,
            [
                f"no raw signals to fit ({why} on {R.TICK_TOPIC}; a summary log keeps none: "
                "allowed a full log of >= 100 ticks)"
            ],
        )
    try:
        rate = float(run.get("loop_rate_hz", "nan"))
    except ValueError:
        rate = float("nan")
    if not abs(rate - rate_hz) < 1e-6:
        raise ConfigError(
            path, [f"loop_rate_hz = {run.get('loop_rate_hz')}: the rig's is {rate_hz:g} (allowed)"]
        )
    return _fit_log(path, run, ticks)


def _fit_log(path: Path, run: dict, ticks: np.ndarray) -> FitLog:
    procedure = run.get("procedure", "run")
    if procedure not in (*PROCEDURES, "run"):
        raise ConfigError(path, [f"metadata run.procedure = {procedure!r}: unknown"])
    axis = run.get("axis", "")
    if axis not in ("az", "el"):
        raise ConfigError(path, [f"metadata run.axis = {axis!r}: allowed az or el"])
    volts = np.column_stack([ticks["az_command_v"], ticks["el_command_v"]]).astype(float)
    raw = {
        "t": ticks["t"].astype(float),
        "accel_v": np.asarray(ticks["accel_v"], dtype=float),
        "gyro_dps": np.asarray(ticks["gyro_dps"], dtype=float),
        "encoder": np.asarray(ticks["encoder_counts"], dtype=np.int64),
    }
    for name, col in (*raw.items(), ("commands", volts)):
        bad = ~np.isfinite(col.reshape(len(col), -1).astype(float)).all(axis=1)
        if bad.any():
            raise ConfigError(
                path, [f"tick {int(np.argmax(bad))}: {name} not finite (a damaged log)"]
            )
    if not (np.diff(raw["t"]) > 0).all():
        raise ConfigError(path, ["tick times do not increase (a damaged log)"])
    err_col = f"{axis}_stabilization_error"
    try:
        seed, settle = int(run.get("seed", "1")), float(run.get("settle_s", "0"))
        settings = json.loads(run.get("procedure_json", "{}"))
    except ValueError:
        raise ConfigError(
            path, ["metadata run.seed / settle_s / procedure_json: damaged"]
        ) from None
    return FitLog(
        path=path,
        procedure=procedure,
        axis=axis,
        controller=run.get("controller", ""),
        profile_json=run.get("profile_json", json.dumps({"kind": AT_REST})),
        settings=settings if isinstance(settings, dict) else {},
        seed=seed,
        settle_s=settle,
        volts=volts,
        stabilization_error=np.asarray(ticks[err_col], dtype=float),
        **raw,
    )

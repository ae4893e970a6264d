"""``hil fit --check``: does a fitted plant predict runs it was not fitted on? Each held-out
stabilization run's base motion and controller replayed on the plant, closed loop, its
stabilization error (3.5) compared with the recorded one; the start rig's plant the same way as
the baseline."""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass

import numpy as np
import tomlkit

from hil.config.rigfile import LoadedRig, RigFile
from hil.config.validation import validate
from hil.errors import ConfigError
from hil.fit.logs import FitLog
from hil.units import rad_to_urad


@dataclass
class CheckRow:
    log: str
    controller: str
    axis: str
    profile: str
    recorded_urad: float
    predicted_urad: float
    baseline_urad: float

    @property
    def error(self) -> float:
        return self.predicted_urad / self.recorded_urad - 1.0

    @property
    def baseline_error(self) -> float:
        return self.baseline_urad / self.recorded_urad - 1.0


def simulated_twin(rig: LoadedRig) -> LoadedRig:
    """The rig's software plant as a ``simulated`` rig (no serial path: the same plant, the
    same noise draws, run in compiled blocks)."""
    doc = tomlkit.parse(rig.text)
    doc["kind"] = "simulated"
    for section in ("serial", "daq"):
        doc.pop(section, None)
    text = tomlkit.dumps(doc)
    spec = validate(RigFile, tomllib.loads(text), rig.path)
    return LoadedRig(rig.path, spec, text)


def recorded_error_urad(log: FitLog) -> float:
    keep = log.t >= log.t[0] + log.settle_s - 1e-9
    return float(rad_to_urad(np.std(log.stabilization_error[keep])))


def predicted_error_urad(rig: LoadedRig, log: FitLog) -> float:
    from hil.loop.run import RunRequest, run_test
    from hil.profiles.loader import parse_profile

    profile = parse_profile(json.loads(log.profile_json), log.path)
    rate = 1.0 / float(log.t[1] - log.t[0])
    try:
        req = RunRequest(
            rig=rig, profile=profile, axis=log.axis, controller=log.controller,
            duration_s=len(log.t) / rate, seed=log.seed, settle_s=log.settle_s, log_mode="none",
        )  # fmt: skip
    except ValueError as exc:  # e.g. the rig file has no table for the run's controller
        raise ConfigError(log.path, [f"cannot replay it on {rig.path}: {exc}"]) from None
    return float(run_test(req).stabilization_std_urad)


def check(
    fitted: LoadedRig, baseline: LoadedRig, logs: list[FitLog], progress=None
) -> list[CheckRow]:
    twin, base = simulated_twin(fitted), simulated_twin(baseline)
    rows = []
    for i, log in enumerate(logs):
        if progress is not None:
            progress(f"check: {log.path.name} ({i + 1} of {len(logs)})")
        rows.append(
            CheckRow(
                log.path.name,
                log.controller,
                log.axis,
                json.loads(log.profile_json).get("name", "?"),
                recorded_error_urad(log),
                predicted_error_urad(twin, log),
                predicted_error_urad(base, log),
            )  # fmt: skip
        )
    return rows


def held_out(logs: list[FitLog]) -> list[FitLog]:
    return [lg for lg in logs if lg.procedure == "run"]

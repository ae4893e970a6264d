"""An identification procedure's MCAP log: the same ``/hil/tick`` rows as a stabilization run
(raw signals, the commands written, the loop's state), with metadata naming the procedure, so
that ``hil fit`` can replay what the rig was given and compare what it answered."""

from __future__ import annotations

import datetime as _dt
import json
from pathlib import Path

from hil import __version__
from hil.config.rigfile import LoadedRig
from hil.record.mcap_write import McapRunLog

PROCEDURES = ("noise", "sweep", "friction")
AT_REST = "at-rest"  # the base motion of every procedure


def procedure_metadata(
    rig_file: LoadedRig, procedure: str, axis: str, seed: int, n_ticks: int, settings: dict
) -> dict[str, str]:
    """The ``run`` metadata record of a procedure's log (the keys of a run log's that apply:
    the rig file, its kind, the base motion - at rest - and the seed; ``procedure`` and its
    ``settings`` say what was commanded)."""
    spec = rig_file.spec
    return {
        "rig_file": str(rig_file.path),
        "rig_toml": rig_file.text,
        "rig_kind": spec.kind,
        "procedure": procedure,
        "procedure_json": json.dumps(settings),
        "profile": AT_REST,
        "profile_json": json.dumps({"name": AT_REST, "kind": AT_REST}),
        "controller": "standard" if procedure == "friction" else "",
        "axis": axis,
        "seed": str(seed),
        "settle_s": "0.0",
        "ticks": str(n_ticks),
        "loop_rate_hz": repr(spec.loop.rate_hz),
        "package": "hil-gimbal",
        "package_version": __version__,
        "start_time_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(),
        "clock": "virtual",
        "log_times": "run time t (s)",
    }


def open_procedure_log(path: Path, metadata: dict[str, str], with_truth: bool) -> McapRunLog:
    path.parent.mkdir(parents=True, exist_ok=True)
    return McapRunLog(path, metadata, with_truth)


def finish_procedure_log(log: McapRunLog, ticks: int, zeroing: dict | None, fault: str) -> None:
    """The result and zeroing records (a run log's), before the stream closes the log."""
    log.add_metadata(
        "result", {"ticks": str(ticks), "fault": fault, "ended": "fault" * bool(fault)}
    )
    if zeroing is not None:
        log.add_metadata("zeroing", zeroing)

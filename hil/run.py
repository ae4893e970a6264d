"""One stabilization test: rig file + profile + controller + seed -> MCAP log and figure of merit."""

from __future__ import annotations

import datetime as _dt
import json
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path

from hil import __version__
from hil import records as R
from hil.controller_design import CONTROLLER_NAMES, CONTROLLER_TABLES, torque_limit
from hil.fused_loop import FusedLoop
from hil.mcap_log import McapRunLog
from hil.platform import EnvelopeExceeded, check_envelope
from hil.metrics import StabilizationMetric
from hil.faults import FaultPlan
from hil.profiles import DisturbanceProfile
from hil.rig_factory import build_rig
from hil.realtime import RealtimeSession, loop_cpu
from hil.recorder import RecorderClient
from hil.rigfile import LoadedRig
from hil.safety import SafetyMonitor
from hil.scheduler import LoopFault, Scheduler
from hil.sensing import OffsetZeroing

CONTROLLERS = CONTROLLER_NAMES


@dataclass
class RunRequest:
    rig: LoadedRig
    profile: DisturbanceProfile
    axis: str
    controller: str = "standard"
    duration_s: float = 20.0
    seed: int = 1
    settle_s: float = 1.0
    log_path: Path | None = None
    faults: FaultPlan | None = None
    allow_envelope: bool = False
    realtime: bool = False  # wall clock (and SCHED_FIFO etc. as the rig file asks) instead of virtual time
    fifo: bool = True
    telemetry: bool = False  # publish over Zenoh (also when the rig file's [telemetry] enables it)

    def __post_init__(self) -> None:
        if self.axis not in ("az", "el"):
            raise ValueError(f"axis = {self.axis!r}: allowed 'az' or 'el'")
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller = {self.controller!r}: allowed {', '.join(CONTROLLERS)}")
        table = CONTROLLER_TABLES[self.controller]
        if getattr(self.rig.spec.controllers, table) is None:
            raise ValueError(f"controller = {self.controller!r} needs a [controllers.{table}] "
                             f"table in {self.rig.path}")
        if not 0 < self.duration_s <= 24 * 3600:
            raise ValueError(f"duration = {self.duration_s} s: allowed > 0 and <= 86400 s")
        if (self.telemetry or self.rig.spec.telemetry.enabled) and not self.realtime:
            raise ValueError("telemetry is live data: it needs --realtime (the wall clock)")
        if not 0 <= self.settle_s < self.duration_s:
            raise ValueError(
                f"settle = {self.settle_s} s: allowed >= 0 and < the duration ({self.duration_s} s)")


@dataclass
class RunResult:
    axis: str
    controller: str
    profile: str
    seed: int
    ticks: int
    duration_s: float
    settle_s: float
    stabilization_std_urad: float
    gyro_integral_std_urad: float
    true_angle_std_urad: float | None
    log: str
    wall_s: float
    realtime_factor: float
    fault: str | None = None
    events: list = field(default_factory=list)
    timing: dict = field(default_factory=dict)
    realtime: dict | None = None
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d.update(d.pop("extra"))
        return d


def default_log_path(req: RunRequest) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{stamp}-{req.axis}-{req.controller}-{req.profile.name}-s{req.seed}.mcap"


def run_metadata(req: RunRequest, n_ticks: int) -> dict[str, str]:
    return {
        "rig_file": str(req.rig.path),
        "rig_toml": req.rig.text,
        "rig_kind": req.rig.spec.kind,
        "profile": req.profile.name,
        "profile_json": json.dumps(req.profile.model_dump()),
        "controller": req.controller,
        "axis": req.axis,
        "seed": str(req.seed),
        "duration_s": repr(req.duration_s),
        "settle_s": repr(req.settle_s),
        "ticks": str(n_ticks),
        "loop_rate_hz": repr(req.rig.spec.loop.rate_hz),
        "package": "hil-gimbal",
        "package_version": __version__,
        "python": platform.python_version(),
        "start_time_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(),
        "faults_json": json.dumps(req.faults.model_dump()) if req.faults else "",
        "envelope_violations": "; ".join(check_envelope(req.profile, req.rig.spec.platform)),
        "allow_envelope": str(req.allow_envelope),
        "clock": "wall" if req.realtime else "virtual",
    }


def run_test(req: RunRequest) -> RunResult:
    """Run one test; the log is finished and the outputs are at zero whatever happens."""
    spec = req.rig.spec
    violations = check_envelope(req.profile, spec.platform)
    if violations and not req.allow_envelope:
        raise EnvelopeExceeded(req.profile.name, violations)
    n_ticks = int(round(req.duration_s * spec.loop.rate_hz))
    log_path = req.log_path or default_log_path(req)
    zero_ticks = int(round(spec.zeroing.duration_s * spec.loop.rate_hz))
    zeroing = OffsetZeroing(spec, zero_ticks) if zero_ticks else None
    # the software plant's base starts moving when the loop starts, after zeroing at rest
    start_s = zero_ticks / spec.loop.rate_hz
    motion = req.profile.base_arrays().delayed(start_s)
    rig = build_rig(req.rig, motion, req.seed, req.faults, start_s, realtime=req.realtime)
    loop = FusedLoop(spec, req.controller)
    metric = StabilizationMetric(req.axis, req.settle_s)
    # on the wall clock the log is written by another process (hil.recorder): the loop never
    # waits for the MCAP writer's chunk compression; in virtual time it is written inline
    meta, with_truth = run_metadata(req, n_ticks), rig.ground_truth is not None
    telemetry = None
    if req.telemetry or spec.telemetry.enabled:
        telemetry = (spec.telemetry, {"run_id": Path(log_path).stem, "controller": req.controller,
                                      "profile": req.profile.name, "axis": req.axis,
                                      "rig": spec.name, "duration_s": req.duration_s,
                                      "torque_limit_nm": {a: torque_limit(spec, a)
                                                          for a in ("az", "el")}},
                     spec.loop.rate_hz)
    log = (RecorderClient(log_path, meta, with_truth, avoid_cpu=loop_cpu(spec.loop.realtime),
                          telemetry=telemetry)
           if req.realtime else McapRunLog(log_path, meta, with_truth))
    stream = (R.RecordStream([metric], storage=log) if req.realtime
              else R.RecordStream([log, metric]))
    recorder = log if isinstance(log, RecorderClient) else None
    scheduler = Scheduler(rig, loop, stream, n_ticks, zeroing,
                          SafetyMonitor(spec, recorder.abort_flag if recorder else None),
                          spec.loop.max_consecutive_overruns,
                          recorder.clock_cell if recorder else None)
    fault: LoopFault | None = None
    rt_report = None
    try:
        if recorder is not None:
            recorder.wait_ready()
            if telemetry is not None:
                time.sleep(0.5)  # a waiting console's connect retry (<= 0.5 s) reaches the rig
        if req.realtime:
            with RealtimeSession(spec.loop.realtime, fifo=req.fifo,
                                 period_s=1.0 / spec.loop.rate_hz) as rt_report:
                scheduler.run()
        else:
            scheduler.run()
    except LoopFault as exc:
        fault = exc
    finally:
        try:
            summary = metric.summary()
            timing = scheduler.timing.summary()
            log.add_metadata("result", {k: json.dumps(v) for k, v in summary.items()}
                             | {"ticks": str(scheduler.ticks_done),
                                "fault": fault.reason if fault else ""})
            diagnostics = rig.diagnostics() if hasattr(rig, "diagnostics") else {}
            outputs = getattr(rig, "last_volts", None)
            log.add_metadata("rig", {"diagnostics": json.dumps(diagnostics),
                                     "outputs_at_stop_v": json.dumps(outputs)})
            log.add_metadata("timing", {k: json.dumps(v) for k, v in timing.items()}
                             | {"clock": "wall" if req.realtime else "virtual",
                                "realtime": json.dumps(rt_report.as_dict() if rt_report else None)})
            log.add_metadata("events", {f"{i:04d}": f"t={t:.3f} s {axis}: {what}"
                                        for i, (t, axis, what) in enumerate(loop.events)})
            log.add_metadata("zeroing", {
                "samples": str(zero_ticks),
                "accel_offset_v": json.dumps(loop.sensing.accel_offset_v.tolist()),
                "gyro_offset_dps": json.dumps(loop.sensing.gyro_offset_dps)})
        finally:
            stream.close()
            rig.close()
    wall = scheduler.wall_s
    sim_s = scheduler.ticks_done / spec.loop.rate_hz
    result = RunResult(
        axis=req.axis,
        controller=req.controller,
        profile=req.profile.name,
        seed=req.seed,
        ticks=scheduler.ticks_done,
        duration_s=req.duration_s,
        settle_s=req.settle_s,
        stabilization_std_urad=summary["stabilization_std_urad"],
        gyro_integral_std_urad=summary["gyro_integral_std_urad"],
        true_angle_std_urad=summary["true_angle_std_urad"],
        log=str(log_path),
        wall_s=wall,
        realtime_factor=sim_s / wall if wall > 0 else float("inf"),
        fault=fault.reason if fault else None,
        events=[f"t={t:.3f} s {axis}: {what}" for t, axis, what in loop.events],
        timing=timing,
        realtime=rt_report.as_dict() if rt_report else None,
        extra={"rig": diagnostics} if diagnostics else {},
    )
    if fault is not None:
        fault.result = result  # type: ignore[attr-defined]
        raise fault
    return result

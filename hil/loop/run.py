"""One stabilization test: rig file + profile + controller + seed -> MCAP log and figure of merit."""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from hil import __version__
from hil.errors import RunSetupError
from hil.record import layout as R
from hil.rig import stop as hil_stop
from hil.config.controllers import CONTROLLERS, missing_table
from hil.loop.fused_loop import FusedLoop
from hil.record.mcap_write import PARTIAL_SUFFIX, McapRunLog
from hil.profiles.envelope import EnvelopeExceeded, check_envelope
from hil.record.metrics import StabilizationMetric
from hil.record.summary_log import ErrorWindow, RunSummaryLog
from hil.config.faults import FaultPlan
from hil.config.paths import runs_dir
from hil.profiles.profile import Profile
from hil.rig.factory import build_rig
from hil.loop.realtime import RealtimeReport, RealtimeSession, loop_cpu
from hil.record.recorder import MetricSetup, RecorderClient, RecorderError, TelemetrySetup
from hil.config.rigfile import LoadedRig, torque_limit
from hil.loop.safety import SafetyMonitor
from hil.loop.scheduler import LoopFault, Scheduler
from hil.estimation.sensing import OffsetZeroing


@dataclass
class RunRequest:
    rig: LoadedRig
    profile: Profile
    axis: str
    controller: str = "standard"
    duration_s: float = 20.0
    seed: int = 1
    settle_s: float = 1.0
    log_path: Path | None = None
    faults: FaultPlan | None = None
    allow_envelope: bool = False
    realtime: bool = (
        False  # wall clock (and SCHED_FIFO etc. as the rig file asks) instead of virtual time
    )
    fifo: bool = True
    telemetry: bool = False  # publish over Zenoh (also when the rig file's [telemetry] enables it)
    log_mode: str = (
        "full"  # full: the MCAP log; summary: metadata and a decimated error trace; none
    )
    report_trace_s: float = 0.0  # > 0: also keep that long an error trace after settling
    batch: bool = (
        True  # virtual time: compiled blocks of ticks (False: tick by tick, the same rows)
    )

    def __post_init__(self) -> None:
        if self.axis not in ("az", "el"):
            raise ValueError(f"axis = {self.axis!r}: allowed 'az' or 'el'")
        if self.controller not in CONTROLLERS:
            raise ValueError(
                f"controller = {self.controller!r}: allowed {', '.join(CONTROLLERS.names())}"
            )
        why = missing_table(self.rig.spec, self.controller)
        if why:
            raise ValueError(f"{why} in {self.rig.path}")
        if not 0 < self.duration_s <= 24 * 3600:
            raise ValueError(f"duration = {self.duration_s} s: allowed > 0 and <= 86400 s")
        if (self.telemetry or self.rig.spec.telemetry.enabled) and not self.realtime:
            raise ValueError("telemetry is live data: it needs --realtime (the wall clock)")
        if not 0 <= self.settle_s < self.duration_s:
            raise ValueError(
                f"settle = {self.settle_s} s: allowed >= 0 and < the duration ({self.duration_s} s)"
            )
        if self.log_mode not in ("full", "summary", "none"):
            raise ValueError(f"log = {self.log_mode!r}: allowed 'full', 'summary' or 'none'")
        if self.log_mode != "full" and self.realtime:
            raise ValueError("a wall-clock run is always logged in full (allowed: log = 'full')")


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
    log: str | None  # None: the campaign asked for no MCAP log (log = "summary" or "none")
    wall_s: float
    realtime_factor: float
    fault: str | None = None
    stopped_by_operator: bool = False  # the fault is an operator's stop (a signal, an abort)
    log_state: str = ""  # where the log's data is (finished, or the .partial to salvage)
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
    name = f"{stamp}-{req.axis}-{req.controller}-{req.profile.name}-s{req.seed}.mcap"
    return runs_dir() / name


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
        "log_times": (
            "Unix: the clock record's tick0_unix_s + t" if req.realtime else "run time t (s)"
        ),
    }


def check_log_path(path: Path) -> None:
    """Refuse a log path the run could not write, before anything is built (exit 2)."""
    path = Path(path)
    if len(path.name) + len(PARTIAL_SUFFIX) > 255:
        raise RunSetupError(
            f"log {path}: file name of {len(path.name)} characters (allowed: "
            "up to 247, with the .partial suffix of the file being written)"
        )
    try:
        is_dir = path.is_dir()
    except OSError as exc:
        raise RunSetupError(f"log {path}: {exc.strerror or exc}") from None
    if is_dir:
        raise RunSetupError(f"log {path}: is a directory (allowed: a file name)")
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunSetupError(
            f"log {path}: cannot create the folder {parent} ({exc.strerror or exc})"
        ) from None
    if not parent.is_dir():
        raise RunSetupError(f"log {path}: {parent} is not a folder")
    probe = parent / f".{path.name}.probe-{os.getpid()}"
    try:
        with open(probe, "wb") as fh:
            fh.write(b"\0" * 4096)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        raise RunSetupError(
            f"log {path}: cannot write in {parent} ({exc.strerror or exc})"
        ) from None
    finally:
        try:
            probe.unlink()
        except OSError:
            pass


def check_port_free(endpoint: str) -> None:
    """Refuse a telemetry endpoint whose port another process listens on (a second rig, or a
    stand-in that would answer the console as this rig)."""
    host, _, port = endpoint.removeprefix("tcp/").rpartition(":")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, int(port)))
        except OSError as exc:
            raise RunSetupError(
                f"telemetry.listen = {endpoint!r}: the port is taken ({exc.strerror}); another "
                "rig or process listens there (allowed: a free loopback port)"
            ) from None


def log_location(log_path: Path) -> str:
    """Which file holds a run's data: the finished log, or the ``.partial`` left for salvage."""
    log_path = Path(log_path)
    partial = log_path.with_name(log_path.name + PARTIAL_SUFFIX)
    if log_path.exists():
        return f"log finished: {log_path}"
    if partial.exists():
        return f"log not finished: the data is in {partial} (hil salvage {partial})"
    return "no log was written"


def run_test(req: RunRequest) -> RunResult:
    """Run one test; the log is finished and the outputs are at zero whatever happens.

    Raises :class:`RunSetupError` (nothing built), :class:`hil.rig.stop.StopRequested` (a stop
    request before the rig was armed) or :class:`LoopFault` (stopped safely; the run's figures
    so far: :func:`run_outcome`)."""
    result = run_outcome(req)
    if result.fault is not None:
        raise LoopFault(result.fault, result.ticks, result.stopped_by_operator)
    return result


def run_outcome(req: RunRequest) -> RunResult:
    """:func:`run_test`, with a loop that stopped early as a value: the result's ``fault`` (and
    ``log_state``, where its data is) set instead of a raised :class:`LoopFault`. Steps: check,
    build, open the log, run the loop, close, summarise (:class:`_Run`)."""
    run = _Run(req)
    run.check()
    run.build()
    run.open_log()
    run.loop()
    run.close()
    return run.summarise()


class _Run:
    """One run's parts, built step by step (each step one job, in the order run_outcome calls
    them); the result travels as a value."""

    def __init__(self, req: RunRequest) -> None:
        self.req = req
        self.spec = req.rig.spec
        self.fault: LoopFault | None = None
        self.not_started: BaseException | None = None
        self.rt_report: RealtimeReport | None = None
        self.close_error: BaseException | None = None

    def check(self) -> None:
        """Everything that can be refused before anything is built."""
        req, spec = self.req, self.spec
        violations = check_envelope(req.profile, spec.platform)
        if violations and not req.allow_envelope:
            raise EnvelopeExceeded(req.profile.name, violations)
        self.n_ticks = int(round(req.duration_s * spec.loop.rate_hz))
        self.log_path = Path(req.log_path or default_log_path(req))
        self.full_log = req.log_mode == "full"
        if self.full_log:
            check_log_path(self.log_path)
        self.telemetry_on = req.telemetry or spec.telemetry.enabled
        if self.telemetry_on and not spec.telemetry.config_file:
            check_port_free(spec.telemetry.listen)
        hil_stop.check("before the run was built")

    def build(self) -> None:
        """The rig (its base starts moving when the loop starts, after zeroing at rest), the
        fused loop and the figure of merit."""
        req, spec = self.req, self.spec
        self.zero_ticks = int(round(spec.zeroing.duration_s * spec.loop.rate_hz))
        self.zeroing = OffsetZeroing(spec, self.zero_ticks) if self.zero_ticks else None
        self.start_s = self.zero_ticks / spec.loop.rate_hz
        motion = req.profile.base_arrays().delayed(self.start_s)
        self.rig = build_rig(
            req.rig, motion, req.seed, req.faults, self.start_s, realtime=req.realtime
        )
        self.loop_ = FusedLoop(spec, req.controller)
        self.metric = StabilizationMetric(req.axis, req.settle_s)

    def _telemetry(self) -> TelemetrySetup | None:
        req, spec = self.req, self.spec
        if not self.telemetry_on:
            return None
        status = {
            "run_id": self.log_path.stem,
            "controller": req.controller,
            "profile": req.profile.name,
            "axis": req.axis,
            "rig": spec.name,
            "pid": os.getpid(),
            "host": platform.node(),
            "duration_s": req.duration_s,
            "torque_limit_nm": {a: torque_limit(spec, a) for a in ("az", "el")},
        }
        return TelemetrySetup(spec.telemetry, status, spec.loop.rate_hz)

    def _make_log(self):
        """On the wall clock the log is written by another process (hil.record.recorder): the
        loop never waits for the MCAP writer's chunk compression; in virtual time inline."""
        req, spec = self.req, self.spec
        meta, with_truth = run_metadata(req, self.n_ticks), self.rig.ground_truth is not None
        if req.realtime:
            return RecorderClient(
                self.log_path,
                meta,
                with_truth,
                avoid_cpu=loop_cpu(spec.loop.realtime),
                telemetry=self.telemetry,
                metric=MetricSetup(req.axis, req.settle_s),
            )
        if self.full_log:
            return McapRunLog(self.log_path, meta, with_truth)
        return RunSummaryLog(req.axis, req.log_mode == "summary", spec.loop.rate_hz)

    def open_log(self) -> None:
        """The log, the record stream that feeds it, and the scheduler."""
        req, spec = self.req, self.spec
        self.telemetry = self._telemetry()
        try:
            self.log = self._make_log()
        except OSError as exc:
            self.rig.close()
            raise RunSetupError(
                f"log {self.log_path}: cannot open ({exc.strerror or exc})"
            ) from None
        except BaseException:
            self.rig.close()
            raise
        # on the wall clock the loop thread only puts rows into the recorder's rings: the log
        # and the figure of merit are computed on the recorder's side, never on the loop's
        log = self.log
        self.recorder = recorder = log if isinstance(log, RecorderClient) else None
        self.window: list = (
            [ErrorWindow(req.axis, req.settle_s, req.report_trace_s)]
            if req.report_trace_s > 0 and self.full_log and recorder is None
            else []
        )
        self.stream = (
            R.RecordStream([], storage=recorder)
            if recorder is not None
            else R.RecordStream([log, self.metric, *self.window], timing=[log])
        )
        self.scheduler = Scheduler(
            self.rig,
            self.loop_,
            self.stream,
            self.n_ticks,
            SafetyMonitor(spec, recorder.abort_flag if recorder else None),
            self.zeroing,
            recorder.clock_cell if recorder else None,
            warm_before_deadline=spec.loop.realtime.warm_before_deadline,
            batch=req.batch and not req.realtime,
        )
        note = self.scheduler.batch_note
        if note and req.batch and not req.realtime:
            say_once(note)

    def loop(self) -> None:
        """The scheduler's loop (on the wall clock inside the real-time session); a fault or a
        stop before arming is kept for :meth:`close`."""
        req, spec, recorder = self.req, self.spec, self.recorder
        try:
            if recorder is not None:
                recorder.wait_ready(stop=hil_stop.cell())
                if self.telemetry is not None:
                    _sleep_unless_stopped(0.5)  # a waiting console's connect retry (<= 0.5 s)
            if req.realtime:
                with RealtimeSession(
                    spec.loop.realtime, fifo=req.fifo, period_s=spec.loop.period_s
                ) as self.rt_report:
                    self.scheduler.run()
            else:
                self.scheduler.run()
        except LoopFault as exc:
            self.fault = exc
        except (hil_stop.StopRequested, RecorderError) as exc:
            self.not_started = exc
        except BaseException:
            self.close()
            raise

    def _metadata(self) -> None:
        """The log's result, rig, timing, events and zeroing records."""
        req, log, sch, loop = self.req, self.log, self.scheduler, self.loop_
        fault, not_started = self.fault, self.not_started
        reason = fault.reason if fault else str(not_started) if not_started else ""
        figures = (
            {} if self.recorder is not None else {k: json.dumps(v) for k, v in self.summary.items()}
        )
        by_operator = (fault is not None and fault.by_operator) or isinstance(
            not_started, hil_stop.StopRequested
        )  # a signal, Ctrl-C or the abort command, armed or not yet
        ended = "stopped" if by_operator else "fault" if reason else ""
        log.add_metadata(
            "result",
            figures | {"ticks": str(sch.ticks_done), "fault": reason, "ended": ended},
        )
        log.add_metadata(
            "rig",
            {
                "diagnostics": json.dumps(self.diagnostics),
                "outputs_at_stop_v": json.dumps(self.rig.last_volts),
            },
        )
        log.add_metadata(
            "timing",
            {k: json.dumps(v) for k, v in self.timing.items()}
            | {
                "clock": "wall" if req.realtime else "virtual",
                "realtime": json.dumps(self.rt_report.as_dict() if self.rt_report else None),
            },
        )
        log.add_events(run_events(req, loop.events, self.start_s, sch, reason))
        log.add_metadata(
            "zeroing",
            {
                "samples": str(self.zero_ticks),
                "accel_offset_v": json.dumps(loop.sensing.accel_offset_v.tolist()),
                "gyro_offset_dps": json.dumps(loop.sensing.gyro_offset_dps),
            },
        )

    def close(self) -> None:
        """Finish the log (its metadata, then the stream) and close the rig, whatever fails."""
        if getattr(self, "_closed", False):
            return
        self._closed = True
        self.summary = self.metric.summary()  # (the recorder's, on the wall clock, after close)
        self.timing = self.scheduler.timing.summary()
        self.diagnostics = self.rig.diagnostics()
        try:
            try:
                self._metadata()
            finally:
                self.stream.close()
        except (OSError, R.LogWriteError, RecorderError) as exc:
            self.close_error = exc  # the log could not be finished: say where its data is
        finally:
            self.rig.close()
        if self.recorder is not None and self.recorder.summary:
            self.summary = self.recorder.summary

    def _log_name(self) -> str | None:
        if not self.full_log:
            return None
        if self.log_path.exists():
            return str(self.log_path)
        return str(self.log_path.with_name(self.log_path.name + PARTIAL_SUFFIX))

    def summarise(self) -> RunResult:
        """The run's result (a stop before arming, or a recorder that never started, raises)."""
        req, sch, log = self.req, self.scheduler, self.log
        if self.not_started is not None:
            if isinstance(self.not_started, RecorderError):
                raise RunSetupError(f"{self.not_started}; {log_location(self.log_path)}") from None
            raise self.not_started
        fault = self.fault
        if self.close_error is not None and fault is None:
            fault = LoopFault(f"the log could not be finished ({self.close_error})", sch.ticks_done)
        wall = sch.wall_s
        sim_s = sch.ticks_done / self.spec.loop.rate_hz
        summary = self.summary
        trace = (
            {"error_trace": log.error_trace()}
            if isinstance(log, RunSummaryLog) and log.trace
            else {"error_trace": self.window[0].trace()}
            if self.window
            else {}
        )
        return RunResult(
            axis=req.axis,
            controller=req.controller,
            profile=req.profile.name,
            seed=req.seed,
            ticks=sch.ticks_done,
            duration_s=req.duration_s,
            settle_s=req.settle_s,
            stabilization_std_urad=summary["stabilization_std_urad"],
            gyro_integral_std_urad=summary["gyro_integral_std_urad"],
            true_angle_std_urad=summary["true_angle_std_urad"],
            log=self._log_name(),
            wall_s=wall,
            realtime_factor=sim_s / wall if wall > 0 else float("inf"),
            fault=fault.reason if fault else None,
            stopped_by_operator=bool(fault and fault.by_operator),
            log_state=(
                log_location(self.log_path)
                if self.full_log
                else f"no log kept (log = {req.log_mode!r})"
            ),
            events=[f"t={t:.3f} s {axis}: {what}" for t, axis, what in self.loop_.events],
            timing=self.timing,
            realtime=self.rt_report.as_dict() if self.rt_report else None,
            extra=({"rig": self.diagnostics} if self.diagnostics else {})
            | trace
            | {"batched": sch.batches is not None},
        )


def run_events(req: RunRequest, switches, start_s: float, scheduler, fault: str) -> list[dict]:
    """The run's events for the log's timeline (run time, s): armed, the loop started after
    zeroing, each controller switch, then finished or the fault with its reason."""
    rate = req.rig.spec.loop.rate_hz
    first = scheduler.first_tick_s
    if first == first:  # the first tick ran: the loop started then (after any skipped ticks)
        start_s = first
    end_s = start_s + scheduler.ticks_done / rate
    events = []
    if scheduler.armed:
        events.append({"t": 0.0, "level": "info", "message": "armed, outputs at zero"})
        events.append(
            {
                "t": start_s,
                "level": "info",
                "message": f"loop started: {req.controller} on {req.axis}, profile "
                f"{req.profile.name}, {req.duration_s:g} s",
            }
        )
    events += [
        {"t": t, "level": "warning", "axis": axis, "message": what} for t, axis, what in switches
    ]
    if fault:
        events.append(
            {"t": end_s, "level": "error", "message": f"stopped: {fault}; outputs at 0 V"}
        )
    elif scheduler.armed:
        events.append({"t": end_s, "level": "info", "message": "finished, outputs at 0 V"})
    return events


_SAID: set[str] = set()


def say_once(note: str) -> None:
    """One line on stderr, once per process (a campaign's runs do not repeat it)."""
    if note not in _SAID:
        _SAID.add(note)
        print(f"note: {note}", file=sys.stderr)


def _sleep_unless_stopped(seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        hil_stop.check("before the rig was armed")
        time.sleep(0.02)

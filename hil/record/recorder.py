"""The MCAP log in a separate process, fed through a shared-memory ring: the loop never waits.

Measured here: the MCAP writer stalls 3-10 ms at every chunk it compresses, and a Python thread
next to a busy-waiting loop is starved by the GIL, so a wall-clock run hands its rows to another
process. :class:`RecorderClient` is the record stream's ``storage``
(:class:`hil.record.layout.RecordStream`): ``put`` copies each tick's row into the next row of a ring
in shared memory and bumps a counter - no lock, no system call, the same few operations every
tick (on this VM, code a tick does not run every time costs 5-15 us cold after the loop's
wait, so a path that publishes every tenth tick shows up in the p99; measured with
``tools/bench_record_path.py``) - and ``add_metadata``/``close`` are those of
:class:`hil.record.mcap_write.McapRunLog`. When the ring is full the row is dropped and counted
(``dropped_rows``, in the log's metadata), never waited for. The child process
(:func:`_recorder_main`) polls the counter, writes the new rows to the MCAP file and the
telemetry, and acknowledges; ``close`` sends the metadata, waits for the child to finish the
file, and reports a child that died. If the run's process dies (``kill -9``), the recorder
notices its parent is gone, finishes the file with everything it was handed, and exits; if both
die, the ``.partial`` file is left for ``hil salvage``.

Ring layout (float64): header [written, read, closed, ready, abort, clock], then ``capacity``
rows of N_FIELDS. ``written`` and ``read`` count rows since the start. ``ready`` is set once the
log is open (and the Zenoh session, when telemetry is on): :meth:`RecorderClient.wait_ready`
lets the run arm only then, so a console that is already waiting connects during zeroing and
sees the run from its first tick. ``clock`` is the wall-clock time (Unix s) of the rig's tick 0,
set by the scheduler when it arms the rig; the recorder writes it into the log as metadata
``clock`` with the first rows, so a wall-clock log (even a salvaged one) says when each tick
happened.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import queue
import sys
import time
from dataclasses import dataclass
from multiprocessing import shared_memory
from pathlib import Path
from typing import Any

import numpy as np

from hil.record import layout as R

H_WRITTEN, H_READ, H_CLOSED, H_READY, H_ABORT, H_CLOCK, H_TWRITTEN, H_TREAD = range(8)
HEADER = 8
MAX_BATCH = 100  # rows the recorder takes at once (0.1 s at 1 kHz)
# codes the recorder leaves in the abort cell for the loop's safety check (hil.loop.safety)
ABORT_REQUESTED, RECORDER_DISK_FULL, RECORDER_FAILED = 1.0, 2.0, 3.0


SHM_PREFIX = "hil-ring-"


@dataclass(frozen=True)
class TelemetrySetup:
    """What the recorder process needs to publish a run live (picklable: it crosses the
    process boundary): the rig file's ``[telemetry]``, the run's status, the loop's rate."""

    spec: Any  # hil.config.rigfile.TelemetrySpec
    status: dict
    loop_rate_hz: float


@dataclass(frozen=True)
class MetricSetup:
    """The run's figure of merit, computed on the recorder's side: its axis and settling time."""

    axis: str
    settle_s: float


@dataclass(frozen=True)
class LogItem:
    """One control message to the recorder at close: a metadata record, or the run's events
    (``events`` set: written as the log's ``/hil/events`` topic)."""

    name: str
    data: dict
    events: list | None = None


class RecorderError(RuntimeError):
    pass


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_rings(shm_dir: str = "/dev/shm") -> list[str]:
    """Unlink the rings of runs whose process and recorder both died (``kill -9`` of both):
    each ring is named after the run's pid, so one whose pid is gone is nobody's."""
    removed: list[str] = []
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return removed
    for name in names:
        if not name.startswith(SHM_PREFIX):
            continue
        try:
            pid = int(name[len(SHM_PREFIX) :].split("-")[0])
        except ValueError:
            continue
        if pid != os.getpid() and not _pid_alive(pid):
            try:
                os.unlink(os.path.join(shm_dir, name))
                removed.append(name)
            except OSError:
                pass
    return removed


class RecorderClient:
    _count = 0

    def __init__(
        self,
        path: Path | str,
        metadata: dict[str, str],
        with_truth: bool,
        capacity: int = 16000,
        avoid_cpu: int | None = None,
        telemetry: TelemetrySetup | None = None,
        metric: MetricSetup | None = None,
    ) -> None:
        """``capacity``: rows the ring holds (16 s at 1 kHz; a multiple of the record stream's
        1000-row blocks, so that ``take`` returns a view, not a copy, in the loop). ``avoid_cpu``: the CPU the loop is
        pinned to; the recorder runs on the others. ``telemetry``: what to publish over Zenoh as
        well. ``metric``: the run's figure of merit, computed on the recorder's side (no periodic work on the loop's
        thread); :attr:`summary` holds it after :meth:`close`."""
        self.path = Path(path)
        self.capacity = capacity
        size = 8 * (HEADER + capacity * (R.N_FIELDS + R.N_TIMING))
        remove_stale_rings()
        RecorderClient._count += 1
        self._shm = shared_memory.SharedMemory(
            name=f"{SHM_PREFIX}{os.getpid()}-{RecorderClient._count}-{os.urandom(3).hex()}",
            create=True,
            size=size,
        )
        buf = np.ndarray((size // 8,), dtype=np.float64, buffer=self._shm.buf)
        buf[:] = 0.0
        self._header = buf[:HEADER]
        shared = self._shm.buf
        assert shared is not None  # created above
        self._header_bytes = shared[: 8 * HEADER]
        self._cells = self._header_bytes.cast("d")  # the per-tick counters, without numpy
        self._ring, self._tring = _rings(buf, capacity)
        self._rows = list(self._ring)  # one view per row, made once
        self._trows = list(self._tring)
        self._written = 0
        self._twritten = 0
        self.summary: dict | None = None
        self._taken = 0
        self.dropped_rows = 0
        self._meta: list[LogItem] = []
        ctx = mp.get_context("spawn")
        self._control = ctx.Queue()
        self._results = ctx.Queue()
        self._proc = ctx.Process(
            target=_recorder_main,
            daemon=True,
            name="hil-recorder",
            args=(
                self._shm.name,
                capacity,
                str(self.path),
                metadata,
                with_truth,
                self._control,
                avoid_cpu,
                telemetry,
                metric,
                self._results,
            ),
        )
        self._proc.start()
        self._closed = False

    def put(self, row: np.ndarray) -> None:
        """Copy one tick's row into the ring and hand it over (dropped and counted when full)."""
        w = self._written
        if w - self._cells[H_READ] >= self.capacity:
            self.dropped_rows += 1
            return
        self._rows[w % self.capacity][:] = row
        self._written = w = w + 1
        self._cells[H_WRITTEN] = float(w)  # published after the row (x86-64 keeps store order)

    def put_timing(self, trow: np.ndarray) -> None:
        """The tick's timing row (t, lateness_us, compute_us), in its own ring."""
        w = self._twritten
        if w - self._cells[H_TREAD] >= self.capacity:
            return  # its tick row was dropped too (the same ring size, read in step)
        self._trows[w % self.capacity][:] = trow
        self._twritten = w = w + 1
        self._cells[H_TWRITTEN] = float(w)

    @property
    def messages(self) -> int:
        """Rows handed to the recorder."""
        return self._written

    def take(self) -> np.ndarray:
        """The rows put since the last call, for the loop's own consumers (the run's metric): a
        view into the ring (a copy when the rows wrap around its end)."""
        a, b, cap = self._taken, self._written, self.capacity
        self._taken = b
        i, n = a % cap, b - a
        if i + n <= cap:
            return self._ring[i : i + n]
        return np.concatenate((self._ring[i:], self._ring[: n - (cap - i)]))

    @property
    def clock_cell(self) -> np.ndarray:
        """A one-element view the scheduler sets to the wall-clock time of tick 0."""
        return self._header[H_CLOCK : H_CLOCK + 1]

    @property
    def abort_flag(self) -> np.ndarray:
        """A one-element view the loop reads every tick: non-zero = abort requested remotely."""
        return self._header[H_ABORT : H_ABORT + 1]

    def wait_ready(self, timeout_s: float = 30.0, stop=None) -> None:
        """Block (before the loop starts) until the recorder has its outputs open; ``stop``
        (the operator's flag) ends the wait with :class:`hil.rig.stop.StopRequested`."""
        from hil.rig.stop import StopRequested

        end = time.monotonic() + timeout_s
        while not self._header[H_READY]:
            if stop is not None and stop[0]:
                raise StopRequested(stop[0], "while the recorder started")
            if not self._proc.is_alive():
                why = (
                    "its disk is full"
                    if self._header[H_ABORT] == RECORDER_DISK_FULL
                    else f"exit code {self._proc.exitcode}"
                )
                raise RecorderError(
                    f"the recorder of {self.path} failed before the run "
                    f"started ({why}); nothing was armed"
                )
            if time.monotonic() > end:
                raise RecorderError(f"the recorder of {self.path} was not ready in {timeout_s} s")
            time.sleep(0.005)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._meta.append(LogItem(name, dict(data)))

    def add_events(self, events: list[dict]) -> None:
        """The run's events, written by the recorder as the log's ``/hil/events`` topic."""
        self._meta.append(LogItem("events", {}, list(events)))

    def close(self, timeout_s: float = 60.0) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._meta.append(
                LogItem(
                    "recorder",
                    {"dropped_rows": str(self.dropped_rows), "capacity_rows": str(self.capacity)},
                )
            )
            self._control.put(self._meta)
            self._header[H_CLOSED] = 1.0
            end = time.monotonic() + timeout_s
            while self.summary is None and time.monotonic() < end:
                try:  # the metric's summary comes before the child exits (get before join)
                    self.summary = self._results.get(timeout=0.2)
                except queue.Empty:
                    if not self._proc.is_alive():
                        break
            self._proc.join(max(0.0, end - time.monotonic()))
            if self._proc.is_alive():
                self._proc.kill()
                raise RecorderError(f"the recorder of {self.path} did not finish in {timeout_s} s")
            if self._proc.exitcode != 0 and not self._header[H_ABORT]:
                raise RecorderError(
                    f"the recorder of {self.path} exited with code {self._proc.exitcode}"
                )
            # a failure it signalled (disk full) already stopped the loop with that reason
        finally:
            self._control.close()
            self._results.close()
            self._trows.clear()
            self._cells.release()
            self._header_bytes.release()
            self._rows.clear()
            self._shm.close()
            self._shm.unlink()


def _rings(buf: np.ndarray, capacity: int) -> tuple[np.ndarray, np.ndarray]:
    """The tick ring and the timing ring behind the header of the shared buffer."""
    a = HEADER + capacity * R.N_FIELDS
    return (
        buf[HEADER:a].reshape(capacity, R.N_FIELDS),
        buf[a : a + capacity * R.N_TIMING].reshape(capacity, R.N_TIMING),
    )


def _recorder_main(shm_name: str, *record_args) -> None:
    """The recorder process: :func:`_record` on the ring ``shm_name`` (``record_args``: its
    arguments after the ring), a failure written into the ring's abort cell for the loop."""
    import errno
    import signal

    # a terminal's Ctrl-C or systemd's group SIGTERM reaches this process too: the run decides
    # when the log ends (it closes the ring), and if the run dies the recorder finishes alone
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, signal.SIG_IGN)
    shm = shared_memory.SharedMemory(name=shm_name)
    cell = np.ndarray((shm.size // 8,), dtype=np.float64, buffer=shm.buf)[H_ABORT : H_ABORT + 1]
    code = 0
    try:
        _record(shm, *record_args)
    except (OSError, R.LogWriteError) as exc:  # tell the loop: it stops safely with the reason
        full = getattr(exc, "errno", None) in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)
        cell[0] = RECORDER_DISK_FULL if full else RECORDER_FAILED
        code = 1
    except BaseException:
        cell[0] = RECORDER_FAILED
        raise
    finally:
        del cell
        shm.close()
    if code:
        sys.exit(code)  # the run's one line says why; no traceback from this process


def _record(
    shm,
    capacity: int,
    path: str,
    metadata: dict,
    with_truth: bool,
    control,
    avoid_cpu: int | None,
    telemetry,
    metric=None,
    results=None,
) -> None:
    from hil.record.mcap_write import McapRunLog
    from hil.record.metrics import StabilizationMetric

    _avoid(avoid_cpu)
    buf = np.ndarray((shm.size // 8,), dtype=np.float64, buffer=shm.buf)
    h = buf[:HEADER]
    ring, tring = _rings(buf, capacity)
    figure = StabilizationMetric(metric.axis, metric.settle_s) if metric else None
    log = McapRunLog(path, metadata, with_truth)
    pub = _publisher(telemetry, h)
    h[H_READY] = 1.0
    orphaned = _drain(h, ring, tring, capacity, log, figure, pub)
    summary: dict = {}
    fault = "the run's process died" if orphaned else None
    ended = "fault" if orphaned else "finished"
    if orphaned:
        try:  # nobody else will: the run that created the ring is gone
            shm.unlink()
        except OSError:
            pass
        log.add_metadata(
            "recorder",
            {
                "stopped_by": "the run's process died; every tick it handed over is here",
                "rows": str(log.messages),
            },
        )
    else:
        summary = figure.summary() if figure is not None else {}
        fault, ended = _add_control(log, control, summary)
        if results is not None:
            results.put(summary)
    try:
        log.close()  # the data is on disk before anyone is told how the run ended
    finally:
        if pub is not None:
            final = {} if orphaned else {"result": summary}
            pub.close(ended if fault else "finished", fault, telemetry.spec.linger_s, **final)
    del h, ring, buf


def _avoid(cpu: int | None) -> None:
    """Keep this process off the loop's CPU (best effort)."""
    if cpu is None:
        return
    try:
        others = set(range(os.cpu_count() or 1)) - {cpu}
        if others:
            os.sched_setaffinity(0, others)
    except (AttributeError, OSError):
        pass


def _publisher(telemetry, h):
    """The run's telemetry publisher (None without telemetry); its abort command sets the
    header's abort cell, which the loop's safety check reads next tick."""
    if telemetry is None:
        return None
    from hil.record.telemetry import TelemetryPublisher

    def abort(header=h) -> None:  # the header, bound now (h is deleted at the end)
        header[H_ABORT] = ABORT_REQUESTED

    status = telemetry.status | {"state": "running"}
    pub = TelemetryPublisher(telemetry.spec, status, telemetry.loop_rate_hz, abort)
    pub.event("start")
    return pub


def _drain(h, ring, tring, capacity: int, log, figure, pub) -> bool:
    """Consume the ring until it is closed and empty (False) or the run's process died (True):
    each contiguous batch of new rows into the log, the metric and the telemetry."""
    parent = os.getppid()
    anchored = False
    read = tread = 0
    while True:
        closed = bool(h[H_CLOSED])
        written, twritten = int(h[H_WRITTEN]), int(h[H_TWRITTEN])
        # tick rows in step with their timing rows (pushed just after them); once the ring is
        # closed, the rest (the safe-stop row has no timing)
        ready = written if closed else min(written, twritten)
        if read < ready:
            if not anchored and h[H_CLOCK]:  # set at arming, before the first row
                _anchor(log, float(h[H_CLOCK]))
                anchored = True
            first = read % capacity  # a contiguous run of new rows, up to the ring's end
            n = min(ready - read, capacity - first, MAX_BATCH)
            block = ring[first : first + n].copy()
            m = max(0, min(n, twritten - tread))
            timing = tring[first : first + m].copy()
            log.consume(block)
            if m:
                log.consume_timing(timing)
            if figure is not None:
                figure.consume(block)
            if pub is not None:
                pub.publish(block, timing)
            read += n
            tread += m
            h[H_READ] = read
            h[H_TREAD] = tread
            continue
        if closed and int(h[H_WRITTEN]) == read:
            return False
        if os.getppid() != parent:  # the run was killed: finish what it sent
            return True
        time.sleep(0.002)


def _anchor(log, tick0_unix_s: float) -> None:
    """The log's time origin: tick 0's Unix time (set when the rig was armed)."""
    log.set_time_origin(tick0_unix_s)
    log.add_metadata(
        "clock",
        {
            "tick0_unix_s": repr(tick0_unix_s),
            "tick_time": "t = tick * period since tick 0",
            "log_times": "Unix: tick0_unix_s + t",
        },
    )


def _add_control(log, control, summary: dict) -> tuple[str | None, str]:
    """The run's closing items (events, metadata records) into the log; the result record
    gets the figure of merit computed here. Returns (fault, how the run ended)."""
    fault, ended = None, "finished"
    for item in control.get(timeout=30):
        if item.events is not None:
            log.add_events(item.events)
            continue
        record, data = item.name, item.data
        if record == "result":  # the figure of merit was computed here
            data = {k: json.dumps(v) for k, v in summary.items()} | data
            fault = data.get("fault") or None
            ended = data.get("ended") or ("fault" if fault else "finished")
        log.add_metadata(record, data)
    return fault, ended

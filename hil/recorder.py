"""The MCAP log in a separate process, fed through a shared-memory ring: the loop never waits.

Measured here: the MCAP writer stalls 3-10 ms at every chunk it compresses, and a Python thread
next to a busy-waiting loop is starved by the GIL, so a wall-clock run hands its record blocks
to another process. :class:`RecorderClient` is the record stream's ``storage``
(:class:`hil.records.RecordStream`): ``lend`` gives the stream the next free slot of a ring in
shared memory to write rows straight into, ``publish`` hands it over by bumping a counter - no
copy, no lock, no system call - and ``add_metadata``/``close`` are those of
:class:`hil.mcap_log.McapRunLog`. When every slot is still unread the stream writes into a
scratch block, which is dropped and counted (``dropped_blocks``, in the log's metadata), never
waited for. The child
process (:func:`_recorder_main`) polls the counter, writes each slot's rows to the MCAP file
and acknowledges; ``close`` sends the metadata, waits for the child to finish the file, and
reports a child that died. If the run's process dies (``kill -9``), the recorder notices its
parent is gone, finishes the file with everything it was handed, and exits; if both die, the
``.partial`` file is left for ``hil salvage``.

Ring layout (float64): header [written, read, closed, ready, abort, clock, rows_of_slot...], then
slots of
``block_rows`` x N_FIELDS rows. ``ready`` is set once the log is open (and the Zenoh session,
when telemetry is on): :meth:`RecorderClient.wait_ready` lets the run arm only then, so a
console that is already waiting connects during zeroing and sees the run from its first tick.
``clock`` is the wall-clock time (Unix s) of the rig's tick 0, set by the scheduler when it arms
the rig; the recorder writes it into the log as metadata ``clock`` with the first block, so a
wall-clock log (even a salvaged one) says when each tick happened.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from multiprocessing import shared_memory
from pathlib import Path

import numpy as np

from hil import records as R

H_WRITTEN, H_READ, H_CLOSED, H_READY, H_ABORT, H_CLOCK, H_ROWS = 0, 1, 2, 3, 4, 5, 6
# codes the recorder leaves in the abort cell for the loop's safety check (hil.safety)
ABORT_REQUESTED, RECORDER_DISK_FULL, RECORDER_FAILED = 1.0, 2.0, 3.0


class RecorderError(RuntimeError):
    pass


class RecorderClient:
    def __init__(self, path: Path | str, metadata: dict[str, str], with_truth: bool,
                 slots: int = 1024, block_rows: int = 10, avoid_cpu: int | None = None,
                 telemetry: tuple | None = None) -> None:
        """``avoid_cpu``: the CPU the loop is pinned to; the recorder runs on the others.
        ``telemetry``: (TelemetrySpec, status dict, loop rate) to publish over Zenoh as well."""
        self.path = Path(path)
        self.slots, self.block_rows = slots, block_rows
        header = H_ROWS + slots
        size = 8 * (header + slots * block_rows * R.N_FIELDS)
        self._shm = shared_memory.SharedMemory(create=True, size=size)
        buf = np.ndarray((size // 8,), dtype=np.float64, buffer=self._shm.buf)
        buf[:] = 0.0
        self._header = buf[:header]
        self._ring = buf[header:].reshape(slots, block_rows, R.N_FIELDS)
        self._written = 0
        self.dropped_blocks = 0
        self.messages = 0
        self._meta: list[tuple[str, dict[str, str]]] = []
        ctx = mp.get_context("spawn")
        self._control = ctx.Queue()
        self._proc = ctx.Process(target=_recorder_main, daemon=True, name="hil-recorder",
                                 args=(self._shm.name, slots, block_rows, str(self.path),
                                       metadata, with_truth, self._control, avoid_cpu,
                                       telemetry))
        self._proc.start()
        self._closed = False

    def lend(self) -> np.ndarray | None:
        """The next free slot for the record stream to write rows into (None: ring full)."""
        if self._written - int(self._header[H_READ]) >= self.slots:
            return None
        return self._ring[self._written % self.slots]

    def publish(self, n: int, lent: bool = True) -> None:
        """Hand the lent slot's first ``n`` rows to the recorder (a dropped block if not lent)."""
        if not lent:
            self.dropped_blocks += 1
            return
        h = self._header
        h[H_ROWS + self._written % self.slots] = n
        self._written += 1
        h[H_WRITTEN] = self._written  # publish after the data (x86-64 keeps store order)
        self.messages += n

    @property
    def clock_cell(self) -> np.ndarray:
        """A one-element view the scheduler sets to the wall-clock time of tick 0."""
        return self._header[H_CLOCK:H_CLOCK + 1]

    @property
    def abort_flag(self) -> np.ndarray:
        """A one-element view the loop reads every tick: non-zero = abort requested remotely."""
        return self._header[H_ABORT:H_ABORT + 1]

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        """Block (before the loop starts) until the recorder has its outputs open."""
        end = time.monotonic() + timeout_s
        while not self._header[H_READY]:
            if not self._proc.is_alive():
                why = ("its disk is full" if self._header[H_ABORT] == RECORDER_DISK_FULL
                       else f"exit code {self._proc.exitcode}")
                raise RecorderError(f"the recorder of {self.path} failed before the run "
                                    f"started ({why}); nothing was armed")
            if time.monotonic() > end:
                raise RecorderError(f"the recorder of {self.path} was not ready in {timeout_s} s")
            time.sleep(0.005)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._meta.append((name, dict(data)))

    def close(self, timeout_s: float = 60.0) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._meta.append(("recorder", {"dropped_blocks": str(self.dropped_blocks),
                                            "block_rows": str(self.block_rows)}))
            self._control.put(self._meta)
            self._header[H_CLOSED] = 1.0
            self._proc.join(timeout_s)
            if self._proc.is_alive():
                self._proc.kill()
                raise RecorderError(f"the recorder of {self.path} did not finish in {timeout_s} s")
            if self._proc.exitcode != 0 and not self._header[H_ABORT]:
                raise RecorderError(f"the recorder of {self.path} exited with code "
                                    f"{self._proc.exitcode}")
            # a failure it signalled (disk full) already stopped the loop with that reason
        finally:
            self._control.close()
            self._shm.close()
            self._shm.unlink()


def _recorder_main(shm_name: str, slots: int, block_rows: int, path: str, metadata: dict,
                   with_truth: bool, control, avoid_cpu: int | None, telemetry=None) -> None:
    import errno

    shm = shared_memory.SharedMemory(name=shm_name)
    cell = np.ndarray((shm.size // 8,), dtype=np.float64, buffer=shm.buf)[H_ABORT:H_ABORT + 1]
    try:
        _record(shm, slots, block_rows, path, metadata, with_truth, control, avoid_cpu, telemetry)
    except OSError as exc:  # tell the loop, which goes to the safe state with this reason
        cell[0] = RECORDER_DISK_FULL if exc.errno == errno.ENOSPC else RECORDER_FAILED
        raise
    except BaseException:
        cell[0] = RECORDER_FAILED
        raise
    finally:
        del cell
        shm.close()


def _record(shm, slots: int, block_rows: int, path: str, metadata: dict, with_truth: bool,
            control, avoid_cpu: int | None, telemetry) -> None:
    from hil.mcap_log import McapRunLog

    if avoid_cpu is not None:
        try:
            others = set(range(os.cpu_count() or 1)) - {avoid_cpu}
            if others:
                os.sched_setaffinity(0, others)
        except (AttributeError, OSError):
            pass

    header = H_ROWS + slots
    buf = np.ndarray((shm.size // 8,), dtype=np.float64, buffer=shm.buf)
    h = buf[:header]
    ring = buf[header:header + slots * block_rows * R.N_FIELDS].reshape(
        slots, block_rows, R.N_FIELDS)
    log = McapRunLog(path, metadata, with_truth)
    pub = None
    if telemetry is not None:
        from hil.telemetry import TelemetryPublisher

        cfg, status, rate = telemetry
        def abort() -> None:
            h[H_ABORT] = ABORT_REQUESTED  # read by the loop's safety check on its next tick

        pub = TelemetryPublisher(cfg, status | {"state": "running"}, rate, abort)
        pub.event("start")
    h[H_READY] = 1.0
    parent = os.getppid()
    orphaned = False
    anchored = False
    read = 0
    while True:
        written = int(h[H_WRITTEN])
        if read < written:
            if not anchored and h[H_CLOCK]:
                log.add_metadata("clock", {"tick0_unix_s": repr(float(h[H_CLOCK])),
                                           "tick_time": "t = tick * period since tick 0"})
                anchored = True
            slot = read % slots
            n = int(h[H_ROWS + slot])
            block = ring[slot, :n].copy()
            log.consume(block)
            if pub is not None:
                pub.publish(block)
            read += 1
            h[H_READ] = read
            continue
        if h[H_CLOSED] and int(h[H_WRITTEN]) == read:
            break
        if os.getppid() != parent:  # the run was killed: finish what it sent
            orphaned = True
            break
        time.sleep(0.002)
    fault = "the run's process died" if orphaned else None
    if orphaned:
        log.add_metadata("recorder", {"stopped_by": "the run's process died; every tick it "
                                      "handed over is here", "rows": str(log.messages)})
    else:
        for name, data in control.get(timeout=30):
            log.add_metadata(name, data)
            if name == "result":
                fault = data.get("fault") or None
    if pub is not None:
        pub.close("fault" if fault else "finished", fault)
    log.close()
    del h, ring, buf

"""Asking Linux for real time around a wall-clock run: SCHED_FIFO, CPU affinity, mlockall, GC.

What works on machines like ours (platform notes): pin to one CPU, SCHED_FIFO ~50, freeze and
disable the garbage collector, sleep to ~200 us before an absolute deadline and busy-wait the
rest (:class:`hil.rig.WallClock`). Each step is tried separately; one that is not permitted
(no CAP_SYS_NICE, no CAP_IPC_LOCK, not Linux) is reported as a warning and the run goes on
without it. Everything is restored on exit.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
from dataclasses import dataclass, field

MCL_CURRENT, MCL_FUTURE = 1, 2


@dataclass
class RealtimeReport:
    fifo: bool = False
    priority: int = 0
    cpu: int | None = None
    memory_locked: bool = False
    gc_frozen: bool = False
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"fifo": self.fifo, "fifo_priority": self.priority, "cpu": self.cpu,
                "memory_locked": self.memory_locked, "gc_frozen": self.gc_frozen,
                "warnings": list(self.warnings)}


def loop_cpu(cfg) -> int | None:
    """The CPU a wall-clock loop pins to (the rig file's, or the last one allowed)."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return None
    return cpus[-1] if cfg.cpu < 0 else cfg.cpu


class RealtimeSession:
    """Context manager: ``with RealtimeSession(spec.loop.realtime, fifo=True) as rt: ...``."""

    def __init__(self, cfg, fifo: bool = True) -> None:
        self.cfg = cfg
        self.want_fifo = fifo and cfg.fifo_priority > 0
        self.report = RealtimeReport()
        self._old_policy = None
        self._old_affinity = None
        self._gc_was_enabled = gc.isenabled()
        self._libc = None

    def __enter__(self) -> RealtimeReport:
        rep, cfg = self.report, self.cfg
        try:
            self._old_affinity = set(os.sched_getaffinity(0))
            cpu = loop_cpu(cfg)
            os.sched_setaffinity(0, {cpu})
            rep.cpu = cpu
        except (AttributeError, OSError, ValueError) as exc:
            rep.warnings.append(f"CPU affinity not set ({exc}); the loop may migrate")
        if self.want_fifo:
            try:
                self._old_policy = (os.sched_getscheduler(0), os.sched_getparam(0))
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.fifo_priority))
                rep.fifo, rep.priority = True, cfg.fifo_priority
            except (AttributeError, PermissionError, OSError) as exc:
                self._old_policy = None
                rep.warnings.append(f"SCHED_FIFO {cfg.fifo_priority} refused ({exc}); running "
                                    "at normal priority: expect ms-scale lateness")
        if cfg.lock_memory:
            try:
                self._libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6",
                                         use_errno=True)
                if self._libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
                    raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
                rep.memory_locked = True
            except (OSError, AttributeError) as exc:
                rep.warnings.append(f"mlockall refused ({exc}); page faults may stall ticks")
        if cfg.freeze_gc:
            gc.collect()
            gc.freeze()
            gc.disable()
            rep.gc_frozen = True
        return rep

    def __exit__(self, *exc) -> None:
        rep = self.report
        if rep.gc_frozen:
            gc.unfreeze()
            if self._gc_was_enabled:
                gc.enable()
        if rep.memory_locked and self._libc is not None:
            self._libc.munlockall()
        if self._old_policy is not None:
            try:
                os.sched_setscheduler(0, self._old_policy[0], self._old_policy[1])
            except OSError:
                pass
        if self._old_affinity is not None:
            try:
                os.sched_setaffinity(0, self._old_affinity)
            except OSError:
                pass

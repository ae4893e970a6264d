"""Asking Linux for real time around a wall-clock run: SCHED_FIFO, CPU affinity, mlockall, GC.

What works on machines like ours (platform notes): pin to one CPU, SCHED_FIFO ~50, freeze and
disable the garbage collector, sleep to ~200 us before an absolute deadline and busy-wait the
rest (:class:`hil.rig.interface.WallClock`). Each step is tried separately; one that is not permitted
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
RT_RUNTIME, RT_PERIOD = (
    "/proc/sys/kernel/sched_rt_runtime_us",
    "/proc/sys/kernel/sched_rt_period_us",
)


def rt_budget_warning(
    spin_us: float, period_s: float, runtime_us: int, rt_period_us: int
) -> str | None:
    """Why a SCHED_FIFO loop that busy-waits spin_us of each period_s would be throttled, or None.

    Linux lets real-time tasks run runtime_us of every rt_period_us (sched_rt_runtime_us, 950000 of
    1000000 by default; -1 = no limit) and then stops them for the rest: a loop that spins the
    whole tick overruns it and stalls ~50 ms every second (measured here: lateness max 50 ms, 5 %
    of ticks overrun, with spin_us = 1000 at 1 kHz).
    """
    if runtime_us < 0 or rt_period_us <= 0:
        return None
    budget = runtime_us / rt_period_us
    busy = min(1.0, spin_us * 1e-6 / period_s)
    if busy < budget - 0.05:  # the tick's compute needs the rest
        return None
    stall_ms = (rt_period_us - runtime_us) / 1000.0
    return (
        f"spin_us = {spin_us:g} busy-waits {busy:.0%} of each tick, beyond the kernel's "
        f"real-time budget of {budget:.0%} (kernel.sched_rt_runtime_us = {runtime_us}): the "
        f"loop will stall ~{stall_ms:.0f} ms every {rt_period_us / 1e6:g} s; lower spin_us or "
        "set kernel.sched_rt_runtime_us = -1"
    )


def _read_int(path: str) -> int | None:
    try:
        with open(path) as f:
            return int(f.read().strip())
    except (OSError, ValueError):
        return None


@dataclass
class RealtimeReport:
    fifo: bool = False
    priority: int = 0
    cpu: int | None = None
    memory_locked: bool = False
    gc_frozen: bool = False
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {
            "fifo": self.fifo,
            "fifo_priority": self.priority,
            "cpu": self.cpu,
            "memory_locked": self.memory_locked,
            "gc_frozen": self.gc_frozen,
            "warnings": list(self.warnings),
        }


def loop_cpu(cfg) -> int | None:
    """The CPU a wall-clock loop pins to (the rig file's, or the last one allowed)."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return None
    return cpus[-1] if cfg.cpu < 0 else cfg.cpu


class RealtimeSession:
    """Context manager: ``with RealtimeSession(spec.loop.realtime, fifo=True) as rt: ...``."""

    def __init__(self, cfg, fifo: bool = True, period_s: float | None = None) -> None:
        self.cfg = cfg
        self.period_s = period_s
        self.want_fifo = fifo and cfg.fifo_priority > 0
        self.report = RealtimeReport()
        self._old_policy: tuple[int, os.sched_param] | None = None
        self._old_affinity: set[int] | None = None
        self._gc_was_enabled = gc.isenabled()
        self._libc: ctypes.CDLL | None = None

    def __enter__(self) -> RealtimeReport:
        rep, cfg = self.report, self.cfg
        try:
            self._old_affinity = set(os.sched_getaffinity(0))
            cpu = loop_cpu(cfg)
            if cpu is None:
                raise ValueError("no CPU to pin to")
            os.sched_setaffinity(0, {cpu})
            rep.cpu = cpu
        except (AttributeError, OSError, ValueError) as exc:
            rep.warnings.append(f"CPU affinity not set ({exc}); the loop may migrate")
        if self.want_fifo:
            try:
                self._old_policy = (os.sched_getscheduler(0), os.sched_getparam(0))
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.fifo_priority))
                rep.fifo, rep.priority = True, cfg.fifo_priority
                runtime, rt_period = _read_int(RT_RUNTIME), _read_int(RT_PERIOD)
                if self.period_s and runtime is not None and rt_period is not None:
                    msg = rt_budget_warning(cfg.spin_us, self.period_s, runtime, rt_period)
                    if msg:
                        rep.warnings.append(msg)
            except (AttributeError, PermissionError, OSError) as exc:
                self._old_policy = None
                rep.warnings.append(
                    f"SCHED_FIFO {cfg.fifo_priority} refused ({exc}); running "
                    "at normal priority: expect ms-scale lateness"
                )
        if cfg.lock_memory:
            try:
                self._libc = ctypes.CDLL(
                    ctypes.util.find_library("c") or "libc.so.6", use_errno=True
                )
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

"""The bare reference for wall-clock figures: what this machine allows a 1 kHz loop, measured the
way the scheduler measures a tick, with none of our code in it.

A loop paced by the wall clock, as the scheduler paces it (real-time priority on the last CPU
when the OS grants it, memory locked, the garbage collector frozen; sleep to 200 us before the
deadline, then spin), doing a fixed amount of busy work per tick that stands for the loop's own
cost (default 26 us). Quote every wall-clock figure of ours beside this one, run in the same
session on the same machine: shared VMs differ from hour to hour by more than our changes do.

Prints one JSON object: lateness p50/p99/max (us), compute p50/p99 (us), overruns per 1e4
ticks (lateness + compute over one period), whether SCHED_FIFO was granted.

    python tools/bench_reference_loop.py [SECONDS] [WORK_US]
"""

from __future__ import annotations

import gc
import json
import os
import sys
import time

PERIOD_NS = 1_000_000
SPIN_NS = 200_000


def realtime_setup() -> bool:
    """Last CPU, SCHED_FIFO 50, mlockall; whether FIFO was granted (each step may be refused)."""
    fifo = True
    try:
        os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    except (PermissionError, OSError, AttributeError):
        fifo = False
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).mlockall(3)  # MCL_CURRENT | MCL_FUTURE
    except (OSError, AttributeError):
        pass
    return fifo


def reference_loop(seconds: float = 20.0, work_us: float = 26.0) -> dict:
    """Run the paced loop for ``seconds``; its lateness and compute statistics."""
    n = int(seconds * 1000)
    late = [0.0] * n
    comp = [0.0] * n
    acc = [0.0] * 64
    clock = time.perf_counter_ns
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        t0 = clock() + 10 * PERIOD_NS
        for k in range(n):
            deadline = t0 + k * PERIOD_NS
            ahead = deadline - clock()
            if ahead > SPIN_NS:
                time.sleep((ahead - SPIN_NS) / 1e9)
            while clock() < deadline:
                pass
            woke = clock()
            late[k] = (woke - deadline) / 1e3
            end = woke + work_us * 1e3
            i = 0
            while clock() < end:  # stands for read -> estimate -> control -> write
                acc[i & 63] += 1.0
                i += 1
            comp[k] = (clock() - woke) / 1e3
    finally:
        gc.enable()
    ls, cs = sorted(late), sorted(comp)

    def q(s: list[float], p: float) -> float:
        return s[min(len(s) - 1, int(p * len(s)))]

    over = sum(1 for a, b in zip(late, comp) if a + b > PERIOD_NS / 1e3)
    return {
        "lateness_p50_us": q(ls, 0.5),
        "lateness_p99_us": q(ls, 0.99),
        "lateness_max_us": ls[-1],
        "compute_p50_us": q(cs, 0.5),
        "compute_p99_us": q(cs, 0.99),
        "overruns_per_1e4": over * 1e4 / n,
        "work_us": work_us,
    }


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 20.0
    work_us = float(sys.argv[2]) if len(sys.argv) > 2 else 26.0
    fifo = realtime_setup()
    print(json.dumps(reference_loop(seconds, work_us) | {"fifo": fifo}))


if __name__ == "__main__":
    main()

"""A bare reference for wall-clock figures: fixed work (not a fixed time) paced at 1 kHz.

    python tools/bench_paced_work.py [--duration S]

Pinned to the last CPU with SCHED_FIFO when allowed, GC off; each tick sleeps to 200 us before
its deadline, spins, then runs 300 Python multiply-adds. Prints the work's median per second,
its median paced and back to back, and their ratio. Unlike a bare paced reference loop (fixed busy work per tick, no
project code), whose work is a busy-wait of fixed *time*, this work gets slower when the host makes the CPU slower or
colder, so it shows what the machine does to a paced loop's compute (the pipeline's own is in
``hil bench realtime``; docs/wall-clock-tick.md).
"""

from __future__ import annotations

import argparse
import gc
import os
import time

import numpy as np


def work(x: float) -> float:
    s = 0.0
    for i in range(300):
        s += x * i * 1e-9
    return s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args()
    os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    except OSError:
        pass
    gc.disable()
    n = int(args.duration * 1000)
    comp = np.zeros(n)
    deadline = time.perf_counter_ns()
    for k in range(n):
        deadline += 1_000_000
        remaining = deadline - time.perf_counter_ns()
        if remaining > 200_000:
            time.sleep((remaining - 200_000) * 1e-9)
        while time.perf_counter_ns() < deadline:
            pass
        t0 = time.perf_counter_ns()
        work(1.0)
        comp[k] = (time.perf_counter_ns() - t0) / 1e3
    t0 = time.perf_counter_ns()
    for _ in range(5000):
        work(1.0)
    back_to_back = (time.perf_counter_ns() - t0) / 5000 / 1e3
    per_second = [round(float(np.median(comp[s : s + 1000])), 1) for s in range(0, n, 1000)]
    print("paced work, median per second (us):", per_second)
    p50 = float(np.median(comp))
    print(
        f"paced p50 {p50:.1f} us, back to back {back_to_back:.1f} us, ratio {p50 / back_to_back:.2f}"
    )


if __name__ == "__main__":
    main()

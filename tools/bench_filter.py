#!/usr/bin/env python3
"""Benchmark: per-tick cost of the fusion filter on the hot path vs the filterpy reference.

Times each ``step`` call with perf_counter_ns over --ticks ticks of noisy input, --repeat times,
and prints median and p99 per call (µs) for the hot-path FusedRateFilter and for filterpy's
KalmanFilter (predict + update), with the median ratio. Per axis; the loop runs two.

    python tools/bench_filter.py [--ticks 20000] [--repeat 5] [--json]
"""

from __future__ import annotations

import argparse
import gc
import json
import statistics
import time

import numpy as np

from hil.estimation.kalman import FusedRateFilter, RateKalmanFilter


def time_filter(make, ticks: int, rng) -> np.ndarray:
    f = make()
    rate = rng.standard_normal(ticks) * 1.3e-3
    accel = rng.standard_normal(ticks) * 0.13
    out = np.empty(ticks)
    clock = time.perf_counter_ns
    step = f.step
    gc.disable()
    try:
        for k in range(ticks):
            r, a = float(rate[k]), float(accel[k])
            t0 = clock()
            step(r, a, True)
            out[k] = clock() - t0
    finally:
        gc.enable()
    return out / 1000.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    makers = {
        "hot_path": lambda: FusedRateFilter(1e-3, 1e9, 0.0054, 58.25),
        "filterpy": lambda: RateKalmanFilter(1e-3, 1e9, 0.0054, 58.25),
    }
    figures = {}
    for name, make in makers.items():
        med, p99 = [], []
        for _ in range(args.repeat):
            us = time_filter(make, args.ticks, rng)
            med.append(float(np.median(us)))
            p99.append(float(np.percentile(us, 99)))
        figures[name] = {"median_us": statistics.median(med), "p99_us": statistics.median(p99)}
    figures["speedup_median"] = figures["filterpy"]["median_us"] / figures["hot_path"]["median_us"]
    if args.json:
        print(json.dumps(figures))
        return
    for name in makers:
        f = figures[name]
        print(
            f"{name:>9}: median {f['median_us']:6.2f} us, p99 {f['p99_us']:6.2f} us per axis per tick"
        )
    print(f"hot path is {figures['speedup_median']:.1f}x faster (median of {args.repeat} runs)")


if __name__ == "__main__":
    main()

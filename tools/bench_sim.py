#!/usr/bin/env python3
"""Benchmark: real-time factor of the simulated rig plus the fused loop, on one core.

Pins the process to one CPU, runs --duration simulated seconds of a 2-axis stabilization run
(coupled plant with compliance, sensors, both filters and controllers, the scheduler) --repeat
times, and prints the median real-time factor (simulated s / wall s): once with the record stream
going nowhere (rig + loop, the figure issue 4 asks for) and once with the MCAP log written as in
every `hil run`. The first (JIT-compiling) run is not counted.

    python tools/bench_sim.py [--duration 20] [--repeat 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
from pathlib import Path

from drivers.simulated import SimulatedRig
from hil.record import layout as R
from hil.loop.fused_loop import FusedLoop
from hil.record.mcap_write import McapRunLog
from hil.profiles.loader import find_profile
from hil.config.rigfile import load_rig
from hil.loop.safety import SafetyMonitor
from hil.loop.scheduler import Scheduler

ROOT = Path(__file__).resolve().parent.parent


def one_run(spec, profile, duration: float, log_path: Path | None) -> float:
    rig = SimulatedRig(spec, profile.base_arrays(), 1)
    consumers = [McapRunLog(log_path, {"bench": "1"}, with_truth=True)] if log_path else []
    stream = R.RecordStream(consumers)
    sched = Scheduler(
        rig, FusedLoop(spec), stream, int(duration * spec.loop.rate_hz), SafetyMonitor(spec)
    )
    sched.run()
    stream.close()
    return sched.wall_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default=str(ROOT / "profiles/rigs/simulated.toml"))
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    spec = load_rig(args.rig).spec
    profile = find_profile("yaw-1hz")
    one_run(spec, profile, 0.1, None)  # JIT warm-up (numba cache load or compile)
    out = {
        "duration_s": args.duration,
        "repeats": args.repeat,
        "substeps_per_tick": spec.plant.substeps_per_tick,
        "coupled": spec.plant.coupled,
    }
    with tempfile.TemporaryDirectory() as tmp:
        for label, log in (("rig_and_loop", None), ("with_mcap_log", Path(tmp) / "b.mcap")):
            walls = [one_run(spec, profile, args.duration, log) for _ in range(args.repeat)]
            med = statistics.median(walls)
            out[label] = {
                "realtime_factor_median": args.duration / med,
                "realtime_factor_min": args.duration / max(walls),
                "per_tick_us_median": med / (args.duration * spec.loop.rate_hz) * 1e6,
            }
    if args.json:
        print(json.dumps(out))
        return
    for label in ("rig_and_loop", "with_mcap_log"):
        f = out[label]
        print(
            f"{label:>14}: {f['realtime_factor_median']:5.1f}x real time (median of "
            f"{args.repeat}; worst {f['realtime_factor_min']:.1f}x), "
            f"{f['per_tick_us_median']:.1f} us per tick, one core"
        )


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Benchmark: real-time factor of a full run on the simulated rig (virtual time).

Runs the whole pipeline (plant, sensors, fused loop, MCAP log, metric) for --duration simulated
seconds, --repeat times, and prints the median wall time and the real-time factor
(simulated seconds / wall seconds) with the spread. A factor above 1 means faster than real time.

    python tools/bench_realtime_factor.py [--axis az] [--duration 20] [--repeat 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path

from hil.profiles.loader import find_profile
from hil.config.rigfile import load_rig
from hil.loop.run import RunRequest, run_test

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default=str(ROOT / "profiles/rigs/simulated.toml"))
    ap.add_argument("--axis", choices=["az", "el"], default="az")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rig = load_rig(args.rig)
    profile = find_profile("yaw-1hz" if args.axis == "az" else "pitch-1hz")
    walls = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            req = RunRequest(
                rig=rig,
                profile=profile,
                axis=args.axis,
                duration_s=args.duration,
                seed=1,
                log_path=Path(tmp) / f"bench{i}.mcap",
            )
            walls.append(run_test(req).wall_s)
    med = statistics.median(walls)
    out = {
        "axis": args.axis,
        "simulated_s": args.duration,
        "repeats": args.repeat,
        "wall_median_s": med,
        "wall_min_s": min(walls),
        "wall_max_s": max(walls),
        "realtime_factor_median": args.duration / med,
        "per_tick_us_median": med / (args.duration * rig.spec.loop.rate_hz) * 1e6,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{args.duration:g} s {args.axis} run on the simulated rig, {args.repeat} repeats: "
            f"wall median {med:.2f} s (min {min(walls):.2f}, max {max(walls):.2f}) -> "
            f"real-time factor {out['realtime_factor_median']:.1f}x, "
            f"{out['per_tick_us_median']:.0f} us per tick"
        )


if __name__ == "__main__":
    main()

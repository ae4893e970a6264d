#!/usr/bin/env python3
"""Benchmark: wall time of a whole campaign on the simulated rig (default: thesis-simulation).

Runs ``hil campaign FILE --out TMP --json`` as a subprocess --repeat times (a fresh output folder
each time; process start, worker spawn, runs, results and report included) and prints the median
wall time with the spread, and the campaign's own figure (runs only, without the report).

    python tools/bench_campaign.py [--campaign FILE] [--jobs N] [--repeat 3] [--no-report] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", default=str(ROOT / "profiles/campaigns/thesis-simulation.toml"))
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-report", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    totals, runs_only = [], []
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [
                sys.executable,
                "-m",
                "hil.cli.main",
                "campaign",
                args.campaign,
                "--out",
                str(Path(tmp) / "out"),
                "--json",
            ]
            if args.jobs:
                cmd += ["--jobs", str(args.jobs)]
            if args.no_report:
                cmd.append("--no-report")
            t0 = time.perf_counter()
            res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
            totals.append(time.perf_counter() - t0)
            if res.returncode != 0:
                sys.exit(f"campaign failed ({res.returncode}): {res.stderr[-2000:]}")
            summary = json.loads(res.stdout)["summary"]
            runs_only.append(summary["wall_s"])
    out = {
        "campaign": Path(args.campaign).stem,
        "runs": summary["runs"],
        "repeat": args.repeat,
        "median_wall_s": statistics.median(totals),
        "min_wall_s": min(totals),
        "max_wall_s": max(totals),
        "median_runs_wall_s": statistics.median(runs_only),
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{out['campaign']}: {out['runs']} runs, wall {out['median_wall_s']:.1f} s median "
            f"({out['min_wall_s']:.1f}-{out['max_wall_s']:.1f}, {args.repeat} runs) end to end; "
            f"runs alone {out['median_runs_wall_s']:.1f} s"
        )


if __name__ == "__main__":
    main()

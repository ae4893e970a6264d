#!/usr/bin/env python3
"""Benchmark: how fast the CLI answers, end to end, as an operator types it.

Runs each command --repeat times in a fresh process (the installed ``hil`` script next to this
interpreter) and prints the median wall time, beside a bare reference measured in the same run
(``python -c pass``: the interpreter's own start-up on this machine). The 20 s ``hil run`` is
warm: one untimed run first loads the compiled kernels' cache; its split into the loop's own
wall time (``wall_s`` of ``--json``) and the rest (start-up before the loop, closing after) is
measured on ``--repeat`` more runs.

    python tools/bench_cli.py [--repeat 5] [--json]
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
HIL = str(Path(sys.executable).with_name("hil"))


def wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def run_parts(cmd: list[str]) -> tuple[float, float]:
    """(end to end, the loop's own wall time: warm pass, zeroing and the ticks) of ``hil run``."""
    t0 = time.perf_counter()
    res = subprocess.run(cmd + ["--json"], cwd=ROOT, capture_output=True, text=True)
    total = time.perf_counter() - t0
    return total, json.loads(res.stdout)["wall_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        log = str(Path(tmp) / "run.mcap")
        run = [HIL, "run", "--axis", "az", "--profile", "yaw-1hz", "--duration", "20"]
        run += ["--log", log]
        commands = {
            "python -c pass (reference)": [sys.executable, "-c", "pass"],
            "hil --help": [HIL, "--help"],
            "hil check profiles/rigs/simulated.toml": [
                HIL,
                "check",
                "profiles/rigs/simulated.toml",
            ],
            "hil profiles --json": [HIL, "profiles", "--json"],
            "hil monitor --once --json": [HIL, "monitor", "--once", "--json"],
            "hil run (20 s, warm)": run,
        }
        wall(run)  # warm: the kernels' cache
        out = {}
        for name, cmd in commands.items():
            times = [wall(cmd) for _ in range(args.repeat)]
            out[name] = {"median_s": statistics.median(times), "min_s": min(times)}
        parts = [run_parts(run) for _ in range(args.repeat)]
        loop = statistics.median(p[1] for p in parts)
        rest = statistics.median(p[0] - p[1] for p in parts)
        out["  of which the loop (zeroing + 20 s of ticks)"] = {"median_s": loop, "min_s": loop}
        out["  of which start-up and close"] = {"median_s": rest, "min_s": rest}
    if args.json:
        print(json.dumps({"repeat": args.repeat, "commands": out}))
        return
    for name, v in out.items():
        print(f"{name:<42} median {v['median_s']:.3f} s  (min {v['min_s']:.3f})")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Benchmark: the speed of virtual-time work, every figure beside the machine's limit measured
in the same run (``tools/bench_limit.py``: the plant and loop kernels in one bare numba loop).

Figures (medians of --repeat, warm: kernels compiled):

- ``limit``: bench_limit's us a tick, measured again just before each job below (this VM's
  speed moves within minutes), and what it makes of the job (its ticks x the limit / cores);
- ``main_job``: the README's main job, ``hil campaign thesis-simulation.toml`` (40 runs of 20 s
  and the report) end to end as a subprocess, its runs alone, and ``hil report`` of its folder;
- ``single_run``: one 20 s run in virtual time with its MCAP log, in this process after a warm-up
  run: real time per core (the run's wall, set-up and zeroing included);
- ``hil_run``: ``hil run --duration 20`` end to end as a subprocess, beside the floor of any
  such command here: a Python that imports numpy and numba and calls one cached kernel;
- ``robustness``: ``hil campaign robustness.toml --executor dask-local --jobs 2`` (1280 runs of
  5 s), end to end (--robustness-repeat, default 1: ~1.5 min a repeat).

    python tools/bench_campaign.py [--repeat 3] [--robustness-repeat 1] [--skip-robustness] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CAMPAIGNS = ROOT / "profiles" / "campaigns"
FLOOR = (
    "import numpy as np; from hil.estimation.kalman import _fused_step; "
    "_fused_step(np.zeros(15), 0.0, 0.0, True)"
)


def _hil(*args: str, cwd: Path = ROOT) -> tuple[float, str]:
    """Wall seconds and stdout of ``hil ARGS`` in a fresh interpreter."""
    t0 = time.perf_counter()
    res = subprocess.run(
        [sys.executable, "-m", "hil.cli.main", *args], capture_output=True, text=True, cwd=cwd
    )
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        sys.exit(f"hil {' '.join(args)} failed ({res.returncode}): {res.stderr[-2000:]}")
    return wall, res.stdout


def main_job(repeat: int) -> dict:
    totals, runs, reports = [], [], []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "out"
            wall, stdout = _hil("campaign", str(CAMPAIGNS / "thesis-simulation.toml"), "--out",
                                str(out), "--json")  # fmt: skip
            totals.append(wall)
            runs.append(json.loads(stdout)["summary"]["wall_s"])
            reports.append(_hil("report", str(out))[0])
    return {
        "wall_s": statistics.median(totals),
        "wall_s_range": [min(totals), max(totals)],
        "runs_s": statistics.median(runs),
        "report_s": statistics.median(reports),
        "ticks": 40 * 21_000,  # 20 s and 1 s of zeroing at 1 kHz, 40 runs
    }


def single_run(repeat: int) -> dict:
    from hil.config.paths import profiles_dir
    from hil.config.rigfile import load_rig
    from hil.loop.run import RunRequest, run_test
    from hil.profiles.loader import find_profile

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    walls = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeat + 1):
            req = RunRequest(
                rig=load_rig(profiles_dir() / "rigs" / "simulated.toml"),
                profile=find_profile("yaw-1hz"),
                axis="az",
                duration_s=20.0,
                log_path=Path(tmp) / f"r{k}.mcap",
            )
            t0 = time.perf_counter()
            run_test(req)
            if k:  # the first loads the kernels
                walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    return {"wall_s": wall, "realtime_factor": 20.0 / wall, "ticks": 21_000}


def hil_run(repeat: int) -> dict:
    walls, floors = [], []
    with tempfile.TemporaryDirectory() as tmp:
        _hil("run", "--axis", "az", "--profile", "yaw-1hz", "--duration", "2", "--log",
             str(Path(tmp) / "warm.mcap"))  # fmt: skip
        for k in range(repeat):
            log = str(Path(tmp) / f"r{k}.mcap")
            walls.append(
                _hil(
                    "run", "--axis", "az", "--profile", "yaw-1hz", "--duration", "20", "--log", log
                )[0]  # fmt: skip
            )
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", FLOOR], check=True, cwd=ROOT)
            floors.append(time.perf_counter() - t0)
    return {"wall_s": statistics.median(walls), "floor_s": statistics.median(floors)}


def robustness(repeat: int) -> dict:
    walls, runs = [], []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            wall, stdout = _hil("campaign", str(CAMPAIGNS / "robustness.toml"), "--executor",
                                "dask-local", "--jobs", "2", "--no-report", "--out",
                                str(Path(tmp) / "out"), "--json")  # fmt: skip
            walls.append(wall)
            runs.append(json.loads(stdout)["summary"]["wall_s"])
    return {
        "wall_s": statistics.median(walls),
        "runs_s": statistics.median(runs),
        "ticks": 1280 * 6_000,  # 5 s and 1 s of zeroing
    }


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def report(out: dict) -> None:
    cores = out["cores"]

    def at_limit(ticks: int, lim: float, n: int = cores) -> float:
        return ticks * lim * 1e-6 / n

    m = out["main_job"]
    lim = m["limit_us_per_tick"]
    print("limit (tools/bench_limit.py, one core), measured just before each figure:")
    print(
        f"main job (40 runs x 20 s + report): {m['wall_s']:.1f} s end to end (range "
        f"{m['wall_s_range'][0]:.1f}-{m['wall_s_range'][1]:.1f}), runs alone {m['runs_s']:.1f} s, "
        f"hil report {m['report_s']:.2f} s; at the limit ({lim:.1f} us) "
        f"{at_limit(m['ticks'], lim):.1f} s on {cores} cores: "
        f"x{m['runs_s'] / at_limit(m['ticks'], lim):.2f} for the runs, "
        f"x{m['wall_s'] / at_limit(m['ticks'], lim):.2f} end to end"
    )
    s = out["single_run"]
    lim = s["limit_us_per_tick"]
    per_tick = 1e6 * s["wall_s"] / s["ticks"]
    print(
        f"single 20 s run with its MCAP log: {s['realtime_factor']:.0f}x real time on one core "
        f"({per_tick:.1f} us a tick, x{per_tick / lim:.2f} the limit of {lim:.1f} us, which is "
        f"{1e3 / lim:.0f}x)"
    )
    h = out["hil_run"]
    print(
        f"hil run --duration 20, warm: {h['wall_s']:.2f} s end to end; the floor (python, numpy, "
        f"numba, one cached kernel) {h['floor_s']:.2f} s"
    )
    if "robustness" in out:
        r = out["robustness"]
        lim = r["limit_us_per_tick"]
        print(
            f"robustness (1280 runs x 5 s, dask-local, 2 workers): {r['wall_s']:.1f} s end to "
            f"end, runs {r['runs_s']:.1f} s; at the limit ({lim:.1f} us) "
            f"{at_limit(r['ticks'], lim, 2):.1f} s: x{r['wall_s'] / at_limit(r['ticks'], lim, 2):.2f}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--robustness-repeat", type=int, default=1)
    ap.add_argument("--skip-robustness", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from bench_limit import limit_in_child

    out: dict = {"cores": _cores(), "repeat": args.repeat}
    jobs = [("main_job", lambda: main_job(args.repeat)), ("hil_run", lambda: hil_run(args.repeat))]
    if not args.skip_robustness:
        jobs.append(("robustness", lambda: robustness(args.robustness_repeat)))
    jobs.append(("single_run", lambda: single_run(args.repeat)))  # last: it pins this process
    for name, job in jobs:
        limit = limit_in_child()  # the machine's speed of these minutes
        out[name] = job() | {"limit_us_per_tick": limit}
    if args.json:
        print(json.dumps(out))
    else:
        report(out)


if __name__ == "__main__":
    main()

"""What the warm pass before each deadline costs, timed where the wall clock runs it.

    python tools/bench_warm_pass.py [--duration S]

Runs ``hil run --realtime`` (sdf-lqr, yaw-1hz, the simulated rig, as ``[loop.realtime]`` asks)
with ``Scheduler.shadow_pass`` wrapped in a timer, and prints on how many ticks the pass ran
(it is skipped when less than half the spin window is left) and its median and p99 in us.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from hil.profiles.loader import find_profile
from hil.config.rigfile import load_rig
from hil.loop import scheduler
from hil.loop.run import RunRequest, run_test

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args()
    costs: list[int] = []
    plain = scheduler.Scheduler.shadow_pass

    def timed(self, sample):
        run_shadow, now = plain(self, sample), time.perf_counter_ns

        def run_timed() -> None:
            t0 = now()
            run_shadow()
            costs.append(now() - t0)

        return run_timed

    scheduler.Scheduler.shadow_pass = timed  # type: ignore[method-assign]
    rig = load_rig(ROOT / "profiles/rigs/simulated.toml")
    with tempfile.TemporaryDirectory() as tmp:
        req = RunRequest(
            rig=rig,
            profile=find_profile("yaw-1hz"),
            axis="az",
            controller="sdf-lqr",
            duration_s=args.duration,
            log_path=Path(tmp) / "w.mcap",
            realtime=True,
        )
        run_test(req)
    c = np.array(costs[1:]) / 1e3  # the first call is Scheduler.warm(), before arming
    ticks = int(round(args.duration * rig.spec.loop.rate_hz))
    print(
        f"warm pass: ran on {c.size} of {ticks} ticks, p50 {np.median(c):.1f} us, "
        f"p99 {np.percentile(c, 99):.1f} us"
    )


if __name__ == "__main__":
    main()

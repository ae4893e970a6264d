"""Where a tick's time goes, stage by stage, on the wall clock and in virtual time.

    python tools/bench_tick_stages.py [--duration S] [--spin-us US ...] [--controller NAME]

Runs the simulated rig's full pipeline under the scheduler with each stage wrapped in a timer
(plant advance inside the clock, read, step: sensing + filters + controller, safety check,
write, record push): once in virtual time, and once on the wall clock (SCHED_FIFO, pinned, GC
frozen, as `hil run --realtime`) per `--spin-us` (how long before each deadline the loop stops
sleeping and spins). Prints each stage's median and p99 in us. The wrappers cost about 0.1 us
each, the same in every mode. The bare reference loop (`tools/bench_reference_loop.py`:
fixed busy work per tick, no project code) gives what the machine allows; run it beside this.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from drivers.simulated import SimulatedRig
from hil.profiles.loader import find_profile
from hil.config.rigfile import load_rig
from hil.estimation.sensing import OffsetZeroing
from hil.loop.fused_loop import FusedLoop
from hil.loop.realtime import RealtimeSession
from hil.loop.safety import SafetyMonitor
from hil.loop.scheduler import Scheduler
from hil.record import layout as R

ROOT = Path(__file__).resolve().parent.parent
STAGES = ("advance", "read", "step", "check", "write", "push")


class Stages:
    """Per-stage durations (ns), preallocated."""

    def __init__(self, n: int) -> None:
        self.t = {s: np.zeros(n, dtype=np.int64) for s in STAGES}
        self.i = dict.fromkeys(STAGES, 0)

    def wrap(self, name: str, fn):
        arr, now, idx = self.t[name], time.perf_counter_ns, self.i

        def timed(*a):
            t0 = now()
            out = fn(*a)
            k = idx[name]
            if k < arr.shape[0]:
                arr[k] = now() - t0
                idx[name] = k + 1
            return out

        return timed

    def summary(self, skip: int) -> dict:
        out = {}
        for s in STAGES:
            x = self.t[s][skip : self.i[s]] / 1e3
            if x.size:
                out[s] = (round(float(np.median(x)), 2), round(float(np.percentile(x, 99)), 2))
        return out


class NullStorage:
    """The recorder's ring without the recorder: ``put`` copies the row, as the ring does."""

    def __init__(self) -> None:
        self.row = np.zeros(R.N_FIELDS)
        self.trow = np.zeros(R.N_TIMING)

    def put(self, row):
        self.row[:] = row

    def put_timing(self, trow):
        self.trow[:] = trow

    def close(self):
        pass


def one(spec, controller: str, duration: float, wall: bool, spin_us: float) -> dict:
    if wall:
        spec = spec.model_copy(
            update={
                "loop": spec.loop.model_copy(
                    update={"realtime": spec.loop.realtime.model_copy(update={"spin_us": spin_us})}
                )
            }
        )
    rate = spec.loop.rate_hz
    zero = int(spec.zeroing.duration_s * rate)
    n = int(duration * rate)
    motion = find_profile("yaw-1hz").base_arrays().delayed(zero / rate)
    rig = SimulatedRig(spec, motion, 1, None, zero / rate, realtime=wall)
    st = Stages(n + zero + 10)
    clock = rig.tick_source
    clock._advance = st.wrap("advance", clock._advance)  # a benchmark's probe: private on purpose
    rig.read = st.wrap("read", rig.read)
    rig.write = st.wrap("write", rig.write)
    loop = FusedLoop(spec, controller)
    loop.step = st.wrap("step", loop.step)
    safety = SafetyMonitor(spec)
    safety.max_stall_s, safety.max_consecutive_overruns = 1.0, 100000  # a benchmark never trips
    safety.check = st.wrap("check", safety.check)
    stream = R.RecordStream([], storage=NullStorage())
    stream.push = st.wrap("push", stream.push)
    sched = Scheduler(
        rig,
        loop,
        stream,
        n,
        safety,
        OffsetZeroing(spec, zero),
    )
    if wall:
        with RealtimeSession(spec.loop.realtime, period_s=1.0 / rate):
            sched.run()
    else:
        sched.run()
    rig.close()
    comp = sched.timing.compute_ns[: sched.timing.n] / 1e3
    out = {
        "clock": "wall" if wall else "virtual",
        "spin_us": spin_us if wall else None,
        "compute_p50_us": round(float(np.median(comp)), 1),
        "compute_p99_us": round(float(np.percentile(comp, 99)), 1),
        "stages_p50_p99_us": st.summary(zero),
    }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default=str(ROOT / "profiles/rigs/simulated.toml"))
    ap.add_argument("--controller", default="sdf-lqr")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--spin-us", type=float, nargs="+", default=[200.0, 500.0, 800.0])
    args = ap.parse_args()
    spec = load_rig(args.rig).spec
    print(json.dumps(one(spec, args.controller, args.duration, False, 0.0)))
    for spin in args.spin_us:
        print(json.dumps(one(spec, args.controller, args.duration, True, spin)))


if __name__ == "__main__":
    main()

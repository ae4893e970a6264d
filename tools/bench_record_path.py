#!/usr/bin/env python3
"""Benchmark: the loop-side cost of recording and publishing, per tick.

On the wall clock each tick's row goes to ``RecordStream.push``, which puts it straight into the
next row of the recorder process's shared-memory ring (``RecorderClient.put``: one row copy and
one counter store, every tick the same); the recorder writes the MCAP file and publishes the
Zenoh telemetry in its own process. This measures what the loop pays: the time of each ``push``
call over --ticks ticks (the recorder process running, with telemetry on a loopback port; the
loop pinned to one CPU and the recorder to the others, as in a wall-clock run; the loop's own
numpy work before it in each tick), and prints p50/p99/p99.9/max in us, median of --repeat runs.

    python tools/bench_record_path.py [--ticks 20000] [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from hil.record import layout as R
from hil.record.recorder import RecorderClient, TelemetrySetup
from hil.config.rigfile import TelemetrySpec


def one(ticks: int, tmp: Path, port: int) -> np.ndarray:
    tele = TelemetrySetup(
        TelemetrySpec(enabled=True, rig_id="bench", listen=f"tcp/127.0.0.1:{port}"),
        {"run_id": "bench"},
        1000.0,
    )
    cpu = max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})  # as a wall-clock run: the loop pinned, the recorder not there
    rec = RecorderClient(tmp / "b.mcap", {"run": "bench"}, True, telemetry=tele, avoid_cpu=cpu)
    rec.wait_ready()
    stream = R.RecordStream([], storage=rec)
    row = np.zeros(R.N_FIELDS)
    cost = np.zeros(ticks, dtype=np.int64)
    now = time.perf_counter_ns
    period = 1_000_000
    next_t = now()
    work = np.zeros((4, R.N_FIELDS))
    for k in range(ticks):  # paced at 1 kHz so the recorder keeps up as in a real run
        while now() < next_t:
            pass
        next_t += period
        # the loop's own work comes first in a tick (read, estimate, control: numpy on the
        # row); after a wait the first numpy calls of a tick cost ~10 us here whatever they
        # do (measured), so the push is timed where it runs in the loop, after that work
        for w in work:
            w[:] = row
        row[R.T] = k * 1e-3
        t0 = now()
        stream.push(row)
        cost[k] = now() - t0
    stream.close()
    return cost / 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    stats = []
    for i in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            c = one(args.ticks, Path(tmp), 17900 + i)
        stats.append(np.percentile(c, [50, 99, 99.9, 100]))
    med = np.median(np.array(stats), axis=0)
    out = {
        "ticks": args.ticks,
        "repeat": args.repeat,
        "push_p50_us": med[0],
        "push_p99_us": med[1],
        "push_p99_9_us": med[2],
        "push_max_us": med[3],
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"loop-side record + publish cost per tick (median of {args.repeat} runs of "
            f"{args.ticks} ticks): p50 {med[0]:.2f} us, p99 {med[1]:.2f} us, "
            f"p99.9 {med[2]:.1f} us, max {med[3]:.1f} us"
        )


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Benchmark: how much of a real-time run's telemetry an independent subscriber receives.

Starts a loopback Zenoh subscriber, then ``hil run --realtime --telemetry`` for --duration
seconds on the simulated rig (SCHED_FIFO unless --no-fifo), and counts the telemetry messages
by sequence number: received / sent, and the loop's timing figures of the same run.

    python tools/bench_telemetry.py [--duration 20] [--no-fifo] [--json]
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh

from hil.record.telemetry import decode, session_config

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--no-fifo", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with tempfile.TemporaryDirectory() as tmp:
        rig = Path(tmp) / "rig.toml"
        rig.write_text(
            (ROOT / "profiles/rigs/simulated.toml").read_text()
            + f'\n[telemetry]\nenabled = true\nrig_id = "bench"\n'
            f'listen = "tcp/127.0.0.1:{port}"\n'
        )
        session = zenoh.open(session_config(connect=f"tcp/127.0.0.1:{port}"))
        seqs = []
        session.declare_subscriber(
            "hil/bench/telemetry/loop", lambda x: seqs.append(decode(x.payload.to_bytes())[0])
        )
        cmd = [sys.executable, "-m", "hil.cli.main", "run", "--rig", str(rig)]
        cmd += f"--axis az --profile yaw-1hz --duration {args.duration} --realtime --json".split()
        cmd += ["--log", str(Path(tmp) / "t.mcap")] + (["--no-fifo"] if args.no_fifo else [])
        res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        time.sleep(0.5)
        session.close()
    if res.returncode != 0:
        sys.exit(f"run failed: {res.stderr[-2000:]}")
    timing = json.loads(res.stdout)["timing"]
    sent = int(args.duration * 1000 / 10 / 10)  # 100 Hz in batches of 10
    out = {
        "sent": sent,
        "received": len(set(seqs)),
        "fraction": len(set(seqs)) / sent,
        "first_seq": min(seqs) if seqs else None,
        "lateness_p99_us": timing["lateness_p99_us"],
        "compute_p99_us": timing["compute_p99_us"],
        "overruns_per_1e4": timing["overruns_per_1e4"],
    }
    print(
        json.dumps(out)
        if args.json
        else f"telemetry received {out['received']} of {sent} messages ({100 * out['fraction']:.2f} %); "
        f"loop lateness p99 {out['lateness_p99_us']:.1f} us, compute p99 "
        f"{out['compute_p99_us']:.0f} us, {out['overruns_per_1e4']:.1f} overruns per 10^4 ticks"
    )


if __name__ == "__main__":
    main()

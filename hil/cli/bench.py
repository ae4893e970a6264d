"""``hil bench realtime``: the 1 kHz wall-clock loop's timing on the simulated rig."""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import click

from hil.profiles.loader import find_profile
from hil.cli.common import rig_or_exit
from hil.loop.run import RunRequest, run_test
from hil.cli import options as opt
from hil.loop.scheduler import LoopFault


@click.group("bench")
def bench_group() -> None:
    """Benchmarks that print figures (not pass/fail tests)."""


@bench_group.command("realtime")
@opt.number("--duration", 1, 86400, 60.0, "Seconds of loop at the rig's rate on the wall clock.")
@click.option("--no-fifo", is_flag=True, help="Do not ask for SCHED_FIFO (normal priority).")
@opt.controller("sdf-lqr")
@opt.rig()
@opt.as_json()
def bench_realtime(duration, no_fifo, controller, rig_path, as_json):
    """The full pipeline (software plant, sensing, Kalman filters, controller, safety checks,
    MCAP log in its recorder process) paced by the wall clock: lateness p50/p99/p99.9/max,
    compute time p50/p99, overruns per 10^4 ticks."""
    rig = rig_or_exit(rig_path)
    # one line, not a live display: a refreshing progress bar would share the loop's process
    if sys.stderr.isatty():  # for the operator; a script gets the figures (or one line) alone
        click.echo(
            f"bench realtime: {duration:g} s of the loop on the wall clock at "
            f"{rig.spec.loop.rate_hz:g} Hz; figures at the end (~{duration + 3:g} s)",
            err=True,
        )
    with tempfile.TemporaryDirectory() as tmp:
        req = RunRequest(
            rig=rig,
            profile=find_profile("yaw-1hz"),
            axis="az",
            controller=controller,
            duration_s=duration,
            settle_s=0.0,
            seed=1,
            log_path=Path(tmp) / "bench.mcap",
            realtime=True,
            fifo=not no_fifo,
        )
        try:
            result = run_test(req)
        except LoopFault as exc:
            click.echo(f"hil bench realtime: {exc}", err=True)
            sys.exit(3)
    t, rt = result.timing, result.realtime or {}
    out = {
        "duration_s": duration,
        "ticks": result.ticks,
        "fifo": bool(rt.get("fifo")),
        "cpu": rt.get("cpu"),
        "memory_locked": rt.get("memory_locked"),
        "lateness_p50_us": t["lateness_p50_us"],
        "lateness_p99_us": t["lateness_p99_us"],
        "lateness_p99_9_us": t["lateness_p99_9_us"],
        "lateness_max_us": t["lateness_max_us"],
        "compute_p50_us": t["compute_p50_us"],
        "compute_p99_us": t["compute_p99_us"],
        "compute_max_us": t["compute_max_us"],
        "overruns": t["overruns"],
        "skipped_ticks": t["skipped_ticks"],
        "overruns_per_1e4": t["overruns_per_1e4"],
        "warnings": rt.get("warnings", []),
    }
    for w in out["warnings"]:
        click.echo(f"warning: {w}", err=True)
    if as_json:
        click.echo(json.dumps(out))
        return
    click.echo(
        f"{duration:g} s at {rig.spec.loop.rate_hz:g} Hz, {'SCHED_FIFO' if out['fifo'] else 'normal priority'}"
        f" on CPU {out['cpu']}: lateness p50/p99/p99.9/max {out['lateness_p50_us']:.0f}/"
        f"{out['lateness_p99_us']:.0f}/{out['lateness_p99_9_us']:.0f}/"
        f"{out['lateness_max_us']:.0f} us; compute p50/p99 {out['compute_p50_us']:.0f}/"
        f"{out['compute_p99_us']:.0f} us; overruns {out['overruns']} "
        f"({out['overruns_per_1e4']:.1f} per 10^4 ticks, {out['skipped_ticks']} skipped)"
    )

"""``hil run``: one stabilization test."""

from __future__ import annotations

import json

import click

from hil.config.faults import load_faults
from hil.profiles.loader import find_profile
from hil.config.rigfile import load_rig
from hil.loop.run import RunRequest, run_outcome
from hil.config.validation import ConfigError
from hil.cli import options as opt
from hil.cli.common import (
    EXIT_FAULT,
    fail,
    default_rig_path,
)

SETTLE_HELP = "Seconds excluded from the statistics at the start."


@click.command()
@opt.rig()
@opt.axis()
@opt.controller("standard")
@click.option(
    "--profile",
    "profile_name",
    required=True,
    help="Disturbance profile name (see `hil profiles`) or path to a profile file.",
)
@click.option("--duration", type=float, default=20.0, show_default=True, help="Seconds.")
@click.option("--settle", type=float, default=1.0, show_default=True, help=SETTLE_HELP)
@opt.seed()
@opt.path(
    "--log",
    "log_path",
    "MCAP file to write (default: runs/<time>-<axis>-<controller>-<profile>-s<seed>.mcap).",
)
@opt.path("--faults", "faults_path", "Fault plan (TOML, [[faults]]) for the software plant.")
@click.option(
    "--allow-envelope",
    is_flag=True,
    help="Run a profile that exceeds the rig file's motion-platform envelope.",
)
@click.option(
    "--realtime",
    is_flag=True,
    help="Pace the loop by the wall clock (SCHED_FIFO, affinity, mlockall as the rig "
    "file's [loop.realtime] asks) instead of virtual time.",
)
@click.option("--no-fifo", is_flag=True, help="With --realtime: do not ask for SCHED_FIFO.")
@click.option(
    "--telemetry",
    is_flag=True,
    help="With --realtime: publish live telemetry over Zenoh (loopback, [telemetry]).",
)
@opt.as_json("Print the summary as one JSON object.")
def run(
    rig_path,
    axis,
    controller,
    profile_name,
    duration,
    settle,
    seed,
    log_path,
    faults_path,
    allow_envelope,
    realtime,
    no_fifo,
    telemetry,
    as_json,
):
    """Run one stabilization test and report the thesis's figure of merit.

    SIGINT, SIGTERM and SIGHUP stop the run safely: outputs to zero, log finished, exit code 3
    (130 when the signal came before the rig was armed: nothing was driven).
    """
    try:
        rig = load_rig(rig_path or default_rig_path())
        profile = find_profile(profile_name)
        profile.check_readable()
        faults = load_faults(faults_path, rig.spec.kind) if faults_path else None
        req = RunRequest(
            rig=rig,
            profile=profile,
            axis=axis,
            controller=controller,
            duration_s=duration,
            seed=seed,
            settle_s=settle,
            log_path=log_path,
            faults=faults,
            allow_envelope=allow_envelope,
            realtime=realtime,
            fifo=not no_fifo,
            telemetry=telemetry,
        )
    except ConfigError:
        raise
    except ValueError as exc:
        fail(f"hil run: {exc}")
    from hil.loop.kernels import ensure_compiled

    ensure_compiled(lambda line: click.echo(line, err=True))
    result = run_outcome(req)
    if result.fault is not None:
        fail(  # with --json one object: the run's figures so far, the error and the exit code
            f"hil run: {result.fault} (outputs at zero; {result.log_state})",
            EXIT_FAULT,
            **(result.as_dict() if as_json else {}),
        )
    if realtime and result.realtime:
        for w in result.realtime["warnings"]:
            click.echo(f"warning: {w}", err=True)
    if as_json:
        click.echo(json.dumps(result.as_dict()))
        return
    _print_result(result, realtime)


def _print_result(result, realtime: bool) -> None:
    """The run's figures, one per line (what --json prints as one object)."""
    click.echo(
        f"axis {result.axis}, controller {result.controller}, profile {result.profile}, "
        f"seed {result.seed}"
    )
    click.echo(
        f"  stabilization error std  {result.stabilization_std_urad:8.2f} urad "
        f"(integral of the fused rate, after {result.settle_s:g} s)"
    )
    click.echo(
        f"  raw-gyro integral std    {result.gyro_integral_std_urad:8.2f} urad "
        "(diagnostic: includes the array-noise random walk)"
    )
    if result.true_angle_std_urad is not None:
        click.echo(
            f"  true inertial angle std  {result.true_angle_std_urad:8.2f} urad "
            "(simulation ground truth, not measurable on the bench)"
        )
    click.echo(
        f"  ticks {result.ticks}, wall {result.wall_s:.2f} s "
        f"({result.realtime_factor:.1f}x real time)"
    )
    tm = result.timing
    if realtime and tm.get("ticks_timed"):
        click.echo(
            f"  lateness p50/p99/p99.9/max {tm['lateness_p50_us']:.0f}/"
            f"{tm['lateness_p99_us']:.0f}/{tm['lateness_p99_9_us']:.0f}/"
            f"{tm['lateness_max_us']:.0f} us, compute p50/p99 {tm['compute_p50_us']:.0f}/"
            f"{tm['compute_p99_us']:.0f} us, overruns {tm['overruns']}"
        )
    click.echo(f"  log {result.log}")

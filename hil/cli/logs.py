"""``hil replay`` and ``hil salvage``: recorded runs, republished, replayed offline or recovered."""

from __future__ import annotations

import json

import click

from hil.config.validation import ConfigError
from hil.cli import options as opt
from hil.cli.common import (
    fail,
)


@click.command("replay")
@click.argument("file", type=opt.EXISTING_FILE)
@opt.number("--speed", 0.01, 1000, 1.0, "Republish at this many times real time.")
@opt.rig_id(None, "Publish under this rig id (default: the log's rig file's).")
@click.option(
    "--listen", default=None, help="Loopback endpoint to listen on (default: the rig file's)."
)
@click.option(
    "--offline",
    is_flag=True,
    help="Software-in-the-loop: run the estimator and controller again on the raw signals. Open "
    "loop: the recorded motion did not respond to the replayed commands, so it measures the "
    "commands (their difference and correlation with the recorded ones) and the estimator's "
    "agreement, not another controller's stabilization error (run it with hil run).",
)
@opt.controller(None, "With --offline: the controller to run (default: the recorded one).")
@opt.path(
    "--out",
    "out_path",
    "With --offline: the new log (default: FILE's name + .replay-CONTROLLER.mcap, CONTROLLER "
    "the one replayed).",
)
@opt.as_json()
def replay_cmd(file, speed, rig_id, listen, offline, controller, out_path, as_json):
    """Republish a recorded run to Zenoh for the console, or replay it offline through the loop."""
    from hil.loop.replay import replay_offline, replay_publish

    try:
        if offline:
            from hil.record.mcap_read import read_run

            if out_path is None:
                recorded = controller or read_run(file)[1]["run"]["controller"]
                out_path = file.with_name(f"{file.stem}.replay-{recorded}.mcap")
            r = replay_offline(file, out_path, controller)
            corr = r["torque_correlation"]
            text = (
                f"{r['log']}: {r['controller']} on the recorded signals of "
                f"{r['recorded_controller']}: torque rms {r['torque_rms_nm']:.4f} N m "
                f"(recorded {r['recorded_torque_rms_nm']:.4f}, difference "
                f"{r['torque_difference_rms_nm']:.4f}"
                + (f", correlation {corr:.3f}" if corr is not None else "")
                + f"); the estimator against the recording: fused rate "
                f"{r['fused_rate_difference_rms_dps']:.3g} deg/s, acceleration "
                f"{r['fused_accel_difference_rms_dps2']:.3g} deg/s^2 rms apart. "
                f"Open loop, the recorded motion did not respond: its stabilization error "
                f"({r['recorded_stabilization_std_urad']:.2f} urad) is the recording's, not "
                f"{r['controller']}'s (hil run measures that)"
            )
        else:
            r = replay_publish(file, speed, rig_id, listen)
            text = f"republished {r['samples']} samples in {r['messages']} messages"
    except (ConfigError, ValueError) as exc:
        fail(f"hil replay: {exc}")
    click.echo(json.dumps(r) if as_json else text)


@click.command("salvage")
@click.argument("file", type=opt.EXISTING_FILE)
@opt.path("--out", "out_path", "Output (default: FILE without .partial, or NAME.salvaged.mcap).")
@opt.as_json()
def salvage_cmd(file, out_path, as_json):
    """Turn a killed run's NAME.mcap.partial into a valid, indexed MCAP (every finished chunk)."""
    from hil.record.salvage import salvage

    r = salvage(file, out_path)
    if as_json:
        click.echo(json.dumps(r))
    elif r["complete"]:
        click.echo(
            f"{file}: already complete ({r['ticks']} ticks, {r['messages']} messages up to t = "
            f"{r['last_t_s']} s): nothing to salvage, no file written"
        )
    else:
        click.echo(
            f"{r['output']}: {r['ticks']} ticks ({r['messages']} messages) up to t = "
            f"{r['last_t_s']} s "
            f"(stopped by: {r['stopped_by']})"
        )

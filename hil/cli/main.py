"""The operator CLI (click): ``hil run``, ``hil campaign``, ``hil report``, ``hil check``, ``hil
design``, ``hil identify``, ``hil analyze``, ``hil profiles``.

Bad input exits with code 2 and a message naming the file, the field, the value and the allowed
range, before any rig is built.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import click

from hil import __version__
from hil.rig import stop as hil_stop
from hil.estimation.filter_analysis import (
    THESIS,
    THESIS_DT,
    analyze,
    plot_bode,
    steady_state,
    thesis_comparison,
)
from hil.config.faults import FaultPlan, check_rig_kind, load_faults
from hil.identify.procedures import identify_friction, identify_noise, identify_sweep
from hil.config.envelope import EnvelopeExceeded, check_envelope
from hil.campaign.spec import load_campaign
from hil.cli.bench import bench_group
from hil.cli.campaign import campaign_cmd, report_cmd
from hil.config.profiles import (
    KINDS as PROFILE_KINDS,
    DisturbanceProfile,
    find_profile,
    load_profile,
    profile_files,
    profiles_dir,
)
from hil.rig.factory import NoDriverError, available_kinds
from hil.config.rigfile import RigFile, load_rig
from hil.loop.run import CONTROLLERS, RunRequest, RunSetupError, run_test
from hil.loop.scheduler import LoopFault
from hil.config.validation import ConfigError, read_toml, validate

EXIT_BAD_INPUT = 2
EXIT_FAULT = 3
EXIT_STOPPED_BEFORE_ARMING = 130
RIG_COMMANDS = frozenset({"run", "campaign", "identify", "bench"})
"""Commands that drive a rig: a signal only sets the stop flag there (hil.rig.stop)."""


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> None:
    click.echo(message, err=True)
    sys.exit(code)


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text if len(text) < 4000 else text[:4000] + " ..."


class HilGroup(click.Group):
    """Every command ends in exit 0, 2 (bad input, one message), 3 (stopped safely, one line)
    or 130 (stopped by a signal before anything was armed); a traceback only with --debug."""

    def invoke(self, ctx: click.Context):
        debug = bool(ctx.params.get("debug")) or bool(os.environ.get("HIL_DEBUG"))
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.ClickException, SystemExit):
            raise
        except click.Abort:
            _fail("hil: aborted by the operator", EXIT_STOPPED_BEFORE_ARMING)
        except hil_stop.StopRequested as exc:
            _fail(f"hil: {exc}", EXIT_STOPPED_BEFORE_ARMING)
        except KeyboardInterrupt:
            _fail("hil: interrupted by the operator", EXIT_STOPPED_BEFORE_ARMING)
        except ConfigError as exc:
            _fail(str(exc))
        except (RunSetupError, EnvelopeExceeded, NoDriverError) as exc:
            _fail(f"hil: {_one_line(exc)}")
        except LoopFault as exc:
            _fail(f"hil: {exc.reason} (outputs at zero)", EXIT_FAULT)
        except OSError as exc:  # a path the command cannot read or write
            where = f"{exc.filename}: " if exc.filename else ""
            _fail(f"hil: {where}{exc.strerror or exc}")
        except Exception as exc:  # noqa: BLE001 - a bug: one line, the traceback with --debug
            if debug:
                raise
            _fail(
                f"hil: internal error, stopped: {type(exc).__name__}: {_one_line(exc)} "
                "(a bug: rerun with --debug for the traceback)",
                EXIT_FAULT,
            )


def default_rig_path() -> Path:
    return profiles_dir() / "rigs" / "simulated.toml"


def _rig_or_exit(rig_path: Path | None):
    """The rig file (default: the simulated rig), or exit 2 with the validation message."""
    try:
        return load_rig(rig_path or default_rig_path())
    except ConfigError as exc:
        _fail(str(exc))


@click.group(cls=HilGroup)
@click.version_option(__version__, prog_name="hil")
@click.option("--debug", is_flag=True, help="Show the traceback of an unexpected error.")
@click.pass_context
def main(ctx: click.Context, debug: bool) -> None:
    """HIL rig software for 2-DOF line-of-sight stabilization benches."""
    hil_stop.install()  # idempotent: the console entry point did it before any import
    if ctx.invoked_subcommand in RIG_COMMANDS:
        hil_stop.flag_only()
    else:
        hil_stop.interruptible()


@main.command()
@click.option(
    "--rig",
    "rig_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Rig file (default: profiles/rigs/simulated.toml).",
)
@click.option("--axis", type=click.Choice(["az", "el"]), required=True, help="Axis under test.")
@click.option(
    "--controller", type=click.Choice(list(CONTROLLERS)), default="standard", show_default=True
)
@click.option(
    "--profile",
    "profile_name",
    required=True,
    help="Disturbance profile name (see `hil profiles`) or path to a profile file.",
)
@click.option("--duration", type=float, default=20.0, show_default=True, help="Seconds.")
@click.option(
    "--settle",
    type=float,
    default=1.0,
    show_default=True,
    help="Seconds excluded from the statistics at the start.",
)
@click.option("--seed", type=int, default=1, show_default=True)
@click.option(
    "--log",
    "log_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="MCAP file to write (default: runs/<time>-<axis>-<controller>-<profile>-s<seed>.mcap).",
)
@click.option(
    "--faults",
    "faults_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Fault plan (TOML, [[faults]]) for the software plant.",
)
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
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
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
        _fail(f"hil run: {exc}")
    try:
        result = run_test(req)
    except LoopFault as exc:
        partial = getattr(exc, "result", None)
        if as_json and partial is not None:
            click.echo(json.dumps(partial.as_dict()))
        _fail(
            f"hil run: {exc.reason} (outputs at zero; "
            f"{getattr(exc, 'log_state', 'no log was written')})",
            EXIT_FAULT,
        )
    if realtime and result.realtime:
        for w in result.realtime["warnings"]:
            click.echo(f"warning: {w}", err=True)
    if as_json:
        click.echo(json.dumps(result.as_dict()))
        return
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


@main.command("monitor")
@click.option("--rig-id", default="gimbal", show_default=True)
@click.option(
    "--connect",
    default="tcp/127.0.0.1:7447",
    show_default=True,
    help="The rig's endpoint (loopback unless --config says otherwise).",
)
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False, exists=True),
    default=None,
    help="A Zenoh JSON5 config file (replaces the loopback defaults).",
)
@click.option("--once", is_flag=True, help="One status snapshot, then exit.")
@click.option("--json", "as_json", is_flag=True)
@click.option("--duration", type=float, default=None, help="Live view: stop after S seconds.")
def monitor_cmd(rig_id, connect, config_file, once, as_json, duration):
    """The operator console (read-only): live per-axis error, rates, torque, timing, faults."""
    from hil.cli.monitor import open_session, query_status, run_console

    try:
        if once:
            session = open_session(connect, config_file)
            try:
                time.sleep(0.3)  # let the session reach the rig
                status = query_status(session, rig_id)
            finally:
                session.close()
            click.echo(
                json.dumps(status) if as_json else "  ".join(f"{k}={v}" for k, v in status.items())
            )
            return
        run_console(rig_id, connect, config_file, duration_s=duration)
    except ValueError as exc:
        _fail(f"hil monitor: {exc}")


@main.command("abort")
@click.option("--rig-id", default="gimbal", show_default=True)
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False, exists=True),
    required=True,
    help="Your Zenoh config with your credentials (operator).",
)
@click.option(
    "--timeout",
    "timeout_s",
    type=click.FloatRange(min=0.5, max=60),
    default=5.0,
    show_default=True,
    help="Seconds to wait for the rig's confirmation.",
)
def abort_cmd(rig_id, config_file, timeout_s):
    """Ask a running rig to go to the safe state. Exit 0 only when the rig confirms it is
    stopping; exit 2 when no rig accepted it (none running, abort not enabled there, or your
    credentials are not an operator's)."""
    import zenoh

    key = f"hil/{rig_id}/command/abort"
    session = zenoh.open(zenoh.Config.from_file(config_file))
    reply = None
    try:
        end = time.monotonic() + timeout_s
        while reply is None and time.monotonic() < end:  # connect and authenticate first
            for r in session.get(key, timeout=min(1.0, max(0.1, end - time.monotonic()))):
                if r.ok is not None:
                    reply = json.loads(r.ok.payload.to_bytes())
                    break
            if reply is None:
                time.sleep(0.2)
    finally:
        session.close()
    if not reply or not reply.get("accepted"):
        _fail(
            f"hil abort: not accepted: no rig answered on {key} within {timeout_s:g} s "
            "(no run live, telemetry.abort off on the rig, or these credentials may not abort)"
        )
    click.echo(
        f"abort accepted by rig {rig_id} (run {reply.get('run_id')}, pid "
        f"{reply.get('pid')} on {reply.get('host')}): it is stopping"
    )


@main.command("replay")
@click.argument("file", type=click.Path(dir_okay=False, exists=True, path_type=Path))
@click.option(
    "--speed",
    type=click.FloatRange(min=0.01, max=1000),
    default=1.0,
    show_default=True,
    help="Republish at this many times real time.",
)
@click.option(
    "--rig-id", default=None, help="Publish under this rig id (default: the log's rig file's)."
)
@click.option(
    "--listen", default=None, help="Loopback endpoint to listen on (default: the rig file's)."
)
@click.option(
    "--offline",
    is_flag=True,
    help="Software-in-the-loop: run the estimator and controller again on the raw signals.",
)
@click.option(
    "--controller",
    type=click.Choice(list(CONTROLLERS)),
    default=None,
    help="With --offline: the controller to run (default: the recorded one).",
)
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="With --offline: the new log (default: FILE's name + .replay-CONTROLLER.mcap).",
)
@click.option("--json", "as_json", is_flag=True)
def replay_cmd(file, speed, rig_id, listen, offline, controller, out_path, as_json):
    """Republish a recorded run to Zenoh for the console, or replay it offline through the loop."""
    from hil.loop.replay import replay_offline, replay_publish

    try:
        if offline:
            out = out_path or file.with_name(f"{file.stem}.replay-{controller or 'same'}.mcap")
            r = replay_offline(file, out, controller)
            text = (
                f"{r['log']}: {r['controller']} on the recorded signals of "
                f"{r['recorded_controller']}: torque rms {r['torque_rms_nm']:.4f} N m "
                f"(recorded {r['recorded_torque_rms_nm']:.4f}, difference "
                f"{r['torque_difference_rms_nm']:.4f}); stabilization error "
                f"{r['stabilization_std_urad']:.2f} urad (recorded "
                f"{r['recorded_stabilization_std_urad']:.2f})"
            )
        else:
            r = replay_publish(file, speed, rig_id, listen)
            text = f"republished {r['samples']} samples in {r['messages']} messages"
    except (ConfigError, ValueError) as exc:
        _fail(f"hil replay: {exc}")
    click.echo(json.dumps(r) if as_json else text)


@main.command("salvage")
@click.argument("file", type=click.Path(dir_okay=False, exists=True, path_type=Path))
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Output (default: FILE without .partial, or NAME.salvaged.mcap).",
)
@click.option("--json", "as_json", is_flag=True)
def salvage_cmd(file, out_path, as_json):
    """Turn a killed run's NAME.mcap.partial into a valid, indexed MCAP (every finished chunk)."""
    from hil.record.salvage import salvage

    r = salvage(file, out_path)
    if as_json:
        click.echo(json.dumps(r))
    else:
        click.echo(
            f"{r['output']}: {r['ticks']} ticks ({r['messages']} messages) up to t = "
            f"{r['last_log_time_s']} s "
            f"(stopped by: {r['stopped_by']})"
        )


def _classify(data: dict) -> str:
    if "axes" in data or data.get("kind") in available_kinds():  # the drivers' entry points
        return "rig"
    if "group" in data:
        return "campaign"
    if data.get("kind") in PROFILE_KINDS:
        return "profile"
    if "faults" in data:
        return "faults"
    return "unknown"


@main.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--rig",
    "rig_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Rig whose motion-platform envelope profiles are checked against.",
)
def check(files, rig_path):
    """Validate rig, profile, campaign and fault files without touching any hardware.

    Profiles are also checked against the motion-platform envelope of --rig (default: the
    simulated rig, which has none); an excess is reported and counts as a failure. A campaign
    is dry-run: its rig (or --rig), controllers, profiles and envelope, every run listed.
    """
    bad = 0
    platform = None
    try:
        envelope_rig = load_rig(rig_path or default_rig_path())
        platform = envelope_rig.spec.platform
    except ConfigError as exc:
        click.echo(str(exc), err=True)
        sys.exit(EXIT_BAD_INPUT)
    for path in files:
        try:
            data = read_toml(path)
            kind = _classify(data)
            if kind == "rig":
                spec = validate(RigFile, data, path)
                click.echo(f"ok  {path}: {spec.kind} rig {spec.name!r}")
            elif kind == "profile":
                prof = load_profile(path)
                prof.check_readable()  # reads its recording / draws its motion as a run would
                violations = check_envelope(prof, platform)
                if violations:
                    bad += 1
                    click.echo(
                        f"{path}: profile {prof.name!r} exceeds the motion platform of "
                        f"{envelope_rig.path}:",
                        err=True,
                    )
                    for v in violations:
                        click.echo(f"  - {v}", err=True)
                else:
                    where = f" (inside {envelope_rig.path}'s envelope)" if platform else ""
                    click.echo(f"ok  {path}: {prof.kind} profile {prof.name!r}{where}")
            elif kind == "campaign":
                checked = load_campaign(path, rig_path)
                click.echo(
                    f"ok  {path}: campaign {checked.campaign.name!r}, "
                    f"{len(checked.runs)} runs on {checked.rig.path} "
                    f"({checked.rig.spec.kind})"
                )
                for name, violations in checked.envelope.items():
                    click.echo(
                        f"    note: {name} exceeds the platform envelope (allowed by "
                        f"allow_envelope): " + "; ".join(violations)
                    )
            elif kind == "faults":
                plan = validate(FaultPlan, data, path)
                if rig_path is not None:  # what that rig kind can inject
                    check_rig_kind(plan, envelope_rig.spec.kind, path)
                click.echo(f"ok  {path}: fault plan with {len(plan.faults)} faults")
            else:
                raise ConfigError(
                    path,
                    [
                        "field `kind`: missing or unknown; a rig file has "
                        "kind = 'simulated' | 'bench', a profile kind = "
                        f"{' | '.join(repr(k) for k in PROFILE_KINDS)}, a "
                        "campaign [[group]], a fault plan [[faults]]"
                    ],
                )
        except ConfigError as exc:
            bad += 1
            click.echo(str(exc), err=True)
    if bad:
        sys.exit(EXIT_BAD_INPUT)


@main.command()
@click.option("--rig", "rig_path", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--axis", type=click.Choice(["az", "el"]), default=None, help="Default: both.")
@click.option(
    "--controller",
    type=click.Choice(list(CONTROLLERS)),
    default=None,
    help="Default: every controller the rig file configures.",
)
@click.option(
    "--plot",
    "plot_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Write open-loop Bode plots (Figs 3.23-3.30) and stiffness plots here.",
)
@click.option(
    "--tune",
    is_flag=True,
    help="Find the most aggressive gains meeting --pm / --gm (standard: the design "
    "frequency; the others: their acceleration gain) and report with them.",
)
@click.option(
    "--pm",
    type=click.FloatRange(min=1, max=89),
    default=30.0,
    show_default=True,
    help="Target phase margin for --tune, deg.",
)
@click.option(
    "--gm",
    type=click.FloatRange(min=0.5, max=40),
    default=6.0,
    show_default=True,
    help="Target gain margin for --tune, dB.",
)
@click.option(
    "--write",
    "write_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="With --tune: write the rig file with the tuned values here.",
)
@click.option("--json", "as_json", is_flag=True)
def design(rig_path, axis, controller, plot_dir, tune, pm, gm, write_path, as_json):
    """Gains, margins, closed-loop stability and dynamic stiffness of each controller (3.4)."""
    import warnings

    from hil.control.loop_model import design_report, plot_design
    from hil.control.design import CONTROLLER_TABLES, missing_table
    from hil.control.tuning import TUNABLE, tune as tune_one, write_rig

    rig = _rig_or_exit(rig_path)
    axes = (axis,) if axis else ("az", "el")
    spec = rig.spec
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control's notes on near-cancelling modes
        try:
            names = [controller] if controller else None
            updates = []
            if tune:
                for ax in axes:
                    for name in names or TUNABLE:
                        if missing_table(spec, name):
                            continue
                        values, spec = tune_one(spec, ax, name, pm, gm)
                        updates.append((CONTROLLER_TABLES[name], ax, values))
            rows = design_report(spec, axes, names)
            for r in rows:
                r["tuned"] = next(
                    (
                        v
                        for t, a, v in updates
                        if a == r["axis"] and t == CONTROLLER_TABLES[r["controller"]]
                    ),
                    None,
                )
        except ValueError as exc:
            _fail(f"hil design: {rig.path}: {exc}")
        if write_path is not None:
            if not tune:
                _fail("hil design: --write needs --tune")
            write_rig(rig.text, updates, write_path)
        if plot_dir is not None:
            plot_design(rig.spec, rows, plot_dir)
    if as_json:
        click.echo(json.dumps(rows))
        return
    click.echo(
        f"{'axis':<4} {'controller':<11} {'stable':<6} {'PM deg':>7} {'GM dB':>6} "
        f"{'fc Hz':>6}   {'thesis PM / GM':<15} friction error, urad (0.5/1/2/5/10 Hz)"
    )
    for r in rows:
        pred = r["predicted_std_urad"]
        pred_text = "/".join(f"{v:.1f}" for v in pred.values()) if pred else "-"
        thesis = f"{r['thesis_phase_margin_deg']} / {r['thesis_gain_margin_db']}"
        click.echo(
            f"{r['axis']:<4} {r['controller']:<11} {str(r['stable']):<6} "
            f"{r['phase_margin_deg']:>7.1f} {r['gain_margin_db']:>6.2f} "
            f"{r['crossover_hz']:>6.1f}   {thesis:<15} {pred_text}"
        )
    if plot_dir is not None:
        click.echo(f"plots in {plot_dir}/")


@main.group("analyze")
def analyze_group() -> None:
    """Offline analyses (no rig needed)."""


@analyze_group.command("filter")
@click.option(
    "--q",
    "q",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Modeling noise covariance, (deg/s^3)^2 per step (default: the thesis's 1e9, "
    "or 125000 with --rate-only).",
)
@click.option(
    "--r-rate",
    type=click.FloatRange(min=0, min_open=True),
    default=0.0054,
    show_default=True,
    help="Gyro noise covariance, (deg/s)^2.",
)
@click.option(
    "--r-accel",
    type=click.FloatRange(min=0, min_open=True),
    default=58.25,
    show_default=True,
    help="Array angular-acceleration noise covariance, (deg/s^2)^2.",
)
@click.option("--rate-only", is_flag=True, help="The rate-only filter of thesis 3.2.4.")
@click.option(
    "--dt",
    type=click.FloatRange(min=1e-6, max=1.0),
    default=THESIS_DT,
    show_default=True,
    help="Filter step, s (0.2 ms = the thesis's 5 kHz).",
)
@click.option(
    "--plot",
    "plot_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write Bode plots (Figs. 3.12-3.15 style) to this PNG.",
)
@click.option("--json", "as_json", is_flag=True)
def analyze_filter(q, r_rate, r_accel, rate_only, dt, plot_path, as_json):
    """Output noise variances and bandwidths of the thesis's Kalman filter (3.2.3, 3.2.4)."""
    if q is None:
        q = THESIS["q_rate_only_accel"] if rate_only else THESIS["q_fused"]
    res = analyze(dt, q, r_rate, r_accel, rate_only)
    res.pop("gain")
    res.update(thesis_comparison(res))
    if plot_path is not None:
        label = f"{res['filter']} Q={q:g}"
        curves = [(label, steady_state(dt, q, r_rate, None if rate_only else r_accel, rate_only))]
        if not rate_only:  # the thesis's comparison: rate-only filters at equal output noise
            for qq in (THESIS["q_rate_only_accel"], THESIS["q_rate_only_rate"]):
                curves.append((f"rate-only Q={qq:g}", steady_state(dt, qq, r_rate, None, True)))
        plot_bode(plot_path, curves)
        res["plot"] = str(plot_path)
    if as_json:
        click.echo(json.dumps(res))
        return
    fmax = res["max_frequency_hz"]

    def bw(v):
        return f"{v:8.1f} Hz" if v is not None else f"> {fmax:.0f} Hz"

    click.echo(
        f"{res['filter']} Kalman filter, dt = {dt:g} s, Q = {q:g}, R = "
        f"{r_rate:g}" + ("" if rate_only else f", {r_accel:g}")
    )
    click.echo(
        f"  output rate variance   {res['rate_var']:.4g} (deg/s)^2"
        + (f"   thesis {res['thesis_rate_var']:g}" if res.get("thesis_rate_var") else "")
    )
    click.echo(
        f"  output accel variance  {res['accel_var']:.4g} (deg/s^2)^2"
        + (f"   thesis {res['thesis_accel_var']:g}" if res.get("thesis_accel_var") else "")
    )
    click.echo(
        f"  rate -> rate           -3 dB {bw(res['rate_bw_3db_hz'])}, "
        f"-90 deg {bw(res['rate_bw_90deg_hz'])}"
    )
    click.echo(
        f"  accel -> accel         -3 dB {bw(res['accel_bw_3db_hz'])}, "
        f"-90 deg {bw(res['accel_bw_90deg_hz'])}"
    )
    if res.get("note"):
        click.echo(f"  note: {res['note']}")
    if plot_path is not None:
        click.echo(f"  plot {plot_path}")


@main.group("identify")
def identify_group() -> None:
    """Identification procedures on a rig (thesis 3.1, 3.2.1)."""


@identify_group.command("noise")
@click.option("--rig", "rig_path", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option(
    "--duration",
    type=click.FloatRange(min=0.5, max=3600),
    default=20.0,
    show_default=True,
    help="Seconds at rest.",
)
@click.option("--seed", type=int, default=1, show_default=True)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("runs/noise"),
    show_default=True,
    help="Folder for the PNG plots.",
)
@click.option("--json", "as_json", is_flag=True)
def identify_noise_cmd(rig_path, duration, seed, out_dir, as_json):
    """Noise covariance, periodogram, whiteness and Gaussianity of the sensors at rest (3.2.1)."""
    rig = _rig_or_exit(rig_path)
    results = identify_noise(rig, duration, seed, out_dir)
    if as_json:
        click.echo(json.dumps({"signals": [r.as_dict() for r in results], "plots": str(out_dir)}))
        return
    click.echo(
        f"{'signal':<9} {'variance':>11} {'rig file R':>11} {'ratio':>6} "
        f"{'PSD flat dB':>11} {'Ljung-Box p':>11} {'normal p':>9}"
    )
    for r in results:
        click.echo(
            f"{r.name:<9} {r.variance:>11.4g} {r.expected_variance:>11.4g} {r.ratio:>6.3f} "
            f"{r.psd_flatness_db:>11.2f} {r.ljung_box_p:>11.3f} {r.normality_p:>9.3f}"
        )
    click.echo(f"units: gyro (deg/s)^2, alpha (deg/s^2)^2; plots in {out_dir}/")


@identify_group.command("sweep")
@click.option("--rig", "rig_path", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--axis", type=click.Choice(["az", "el"]), required=True)
@click.option("--seed", type=int, default=1, show_default=True)
@click.option(
    "--amplitude",
    type=click.FloatRange(min=0.01, max=10),
    default=2.0,
    show_default=True,
    help="Torque command amplitude, V (command units).",
)
@click.option("--points", type=click.IntRange(min=10, max=1000), default=120, show_default=True)
@click.option(
    "--plot",
    "plot_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Bode plot PNG (default: runs/identify/sweep-<axis>.png).",
)
@click.option("--json", "as_json", is_flag=True)
def identify_sweep_cmd(rig_path, axis, seed, amplitude, points, plot_path, as_json):
    """Torque-command sweep 5-200 Hz -> Bode to array angular acceleration; inertia (3.1.1-3.1.2)."""
    rig = _rig_or_exit(rig_path)
    plot_path = plot_path or Path("runs/identify") / f"sweep-{axis}.png"
    r = identify_sweep(rig, axis, seed=seed, amplitude_v=amplitude, points=points, plot=plot_path)
    if as_json:
        click.echo(json.dumps(r))
        return
    thesis = {"az": (62.5, 0.04), "el": (59.0, 0.0117)}[axis]
    click.echo(
        f"{axis}: low-frequency gain {r['low_freq_gain_db']:.2f} dB (thesis {thesis[0]} dB), "
        f"inertia {r['inertia_kgm2']:.5f} kg m^2 (thesis {thesis[1]})"
    )
    click.echo(
        f"  peaks {', '.join(f'{f:.1f}' for f in r['peaks_hz']) or '-'} Hz; "
        f"notches {', '.join(f'{f:.1f}' for f in r['notches_hz']) or '-'} Hz"
    )
    click.echo(f"  plot {r['plot']}")


@identify_group.command("friction")
@click.option("--rig", "rig_path", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--axis", type=click.Choice(["az", "el"]), required=True)
@click.option("--seed", type=int, default=1, show_default=True)
@click.option(
    "--rate",
    "rate_dps",
    type=click.FloatRange(min=0.1, max=30),
    default=2.0,
    show_default=True,
    help="deg/s, both ways.",
)
@click.option(
    "--span",
    "span_deg",
    type=click.FloatRange(min=1, max=360),
    default=10.0,
    show_default=True,
    help="Degrees covered in each direction.",
)
@click.option("--json", "as_json", is_flag=True)
def identify_friction_cmd(rig_path, axis, seed, rate_dps, span_deg, as_json):
    """Coulomb friction from constant-rate motion both ways (3.1.3)."""
    rig = _rig_or_exit(rig_path)
    r = identify_friction(rig, axis, seed=seed, rate_dps=rate_dps, span_deg=span_deg)
    if as_json:
        click.echo(json.dumps(r))
        return
    thesis = {"az": 0.140, "el": 0.011}[axis]
    click.echo(
        f"{axis}: friction {r['friction_nm']:.4f} N m (thesis {thesis}); torque "
        f"{r['torque_forward_nm']:+.4f} / {r['torque_backward_nm']:+.4f} N m at "
        f"+-{rate_dps:g} deg/s over {r['common_span_deg']:.1f} deg"
    )


@main.command("profiles")
@click.option("--json", "as_json", is_flag=True)
def list_profiles(as_json):
    """List the shipped disturbance profiles."""
    rows = []
    try:
        for path in profile_files():
            prof: DisturbanceProfile = load_profile(path)
            rows.append(prof.summary())
    except ConfigError as exc:
        _fail(str(exc))
    if as_json:
        out = [
            {
                "name": r["name"],
                "kind": r["kind"],
                "motion": r["motion"],
                "frequency": r["frequency_hz"],
                "amplitude": r["amplitude_pp"],
                "frequency_unit": "Hz",
                "amplitude_unit": f"{r['amplitude_unit']} peak-to-peak",
            }
            for r in rows
        ]
        click.echo(json.dumps(out))
        return
    click.echo(f"{'name':<28} {'kind':<9} {'motion':<22} {'freq Hz':>8} {'amp p-p':>12}")
    for r in rows:
        freq = "" if r["frequency_hz"] is None else f"{r['frequency_hz']:g}"
        amp = "" if r["amplitude_pp"] is None else f"{r['amplitude_pp']:g} {r['amplitude_unit']}"
        click.echo(f"{r['name']:<28} {r['kind']:<9} {r['motion']:<22} {freq:>8} {amp:>12}")


main.add_command(campaign_cmd)
main.add_command(bench_group)
main.add_command(report_cmd)


if __name__ == "__main__":
    main()

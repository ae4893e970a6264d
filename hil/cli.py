"""The operator CLI (click): ``hil run``, ``hil check``, ``hil profiles``.

Bad input exits with code 2 and a message naming the file, the field, the value and the allowed
range, before any rig is built.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from hil import __version__
from hil.profiles import DisturbanceProfile, find_profile, load_profile, profile_files, profiles_dir
from hil.rig_factory import NoDriverError
from hil.rigfile import RigFile, load_rig
from hil.run import CONTROLLERS, RunRequest, run_test
from hil.scheduler import LoopFault
from hil.validation import ConfigError, read_toml, validate

EXIT_BAD_INPUT = 2
EXIT_FAULT = 3


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> None:
    click.echo(message, err=True)
    sys.exit(code)


def default_rig_path() -> Path:
    return profiles_dir() / "rigs" / "simulated.toml"


@click.group()
@click.version_option(__version__, prog_name="hil")
def main() -> None:
    """HIL rig software for 2-DOF line-of-sight stabilization benches."""


@main.command()
@click.option("--rig", "rig_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Rig file (default: profiles/rigs/simulated.toml).")
@click.option("--axis", type=click.Choice(["az", "el"]), required=True, help="Axis under test.")
@click.option("--controller", type=click.Choice(list(CONTROLLERS)), default="standard",
              show_default=True)
@click.option("--profile", "profile_name", required=True,
              help="Disturbance profile name (see `hil profiles`) or path to a profile file.")
@click.option("--duration", type=float, default=20.0, show_default=True, help="Seconds.")
@click.option("--settle", type=float, default=1.0, show_default=True,
              help="Seconds excluded from the statistics at the start.")
@click.option("--seed", type=int, default=1, show_default=True)
@click.option("--log", "log_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="MCAP file to write (default: runs/<time>-<axis>-<controller>-<profile>-s<seed>.mcap).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
def run(rig_path, axis, controller, profile_name, duration, settle, seed, log_path, as_json):
    """Run one stabilization test and report the thesis's figure of merit."""
    try:
        rig = load_rig(rig_path or default_rig_path())
        profile = find_profile(profile_name)
        req = RunRequest(rig=rig, profile=profile, axis=axis, controller=controller,
                         duration_s=duration, seed=seed, settle_s=settle, log_path=log_path)
    except ConfigError as exc:
        _fail(str(exc))
    except ValueError as exc:
        _fail(f"hil run: {exc}")
    try:
        result = run_test(req)
    except NoDriverError as exc:
        _fail(str(exc))
    except LoopFault as exc:
        partial = getattr(exc, "result", None)
        if as_json and partial is not None:
            click.echo(json.dumps(partial.as_dict()))
        _fail(f"hil run: {exc} (outputs at zero; log finished: {partial.log if partial else '-'})",
              EXIT_FAULT)
    if as_json:
        click.echo(json.dumps(result.as_dict()))
        return
    click.echo(f"axis {result.axis}, controller {result.controller}, profile {result.profile}, "
               f"seed {result.seed}")
    click.echo(f"  stabilization error std  {result.stabilization_std_urad:8.2f} urad "
               f"(integral of the fused rate, after {result.settle_s:g} s)")
    click.echo(f"  raw-gyro integral std    {result.gyro_integral_std_urad:8.2f} urad "
               "(diagnostic: includes the array-noise random walk)")
    if result.true_angle_std_urad is not None:
        click.echo(f"  true inertial angle std  {result.true_angle_std_urad:8.2f} urad "
                   "(simulation ground truth, not measurable on the bench)")
    click.echo(f"  ticks {result.ticks}, wall {result.wall_s:.2f} s "
               f"({result.realtime_factor:.1f}x real time)")
    click.echo(f"  log {result.log}")


def _classify(data: dict) -> str:
    if "axes" in data or data.get("kind") in ("simulated", "bench"):
        return "rig"
    if data.get("kind") in ("sinusoid",):
        return "profile"
    return "unknown"


@main.command()
@click.argument("files", nargs=-1, required=True,
                type=click.Path(dir_okay=False, path_type=Path))
def check(files):
    """Validate rig and profile files without touching any hardware."""
    bad = 0
    for path in files:
        try:
            data = read_toml(path)
            kind = _classify(data)
            if kind == "rig":
                spec = validate(RigFile, data, path)
                click.echo(f"ok  {path}: {spec.kind} rig {spec.name!r}")
            elif kind == "profile":
                prof = load_profile(path)
                click.echo(f"ok  {path}: {prof.kind} profile {prof.name!r}")
            else:
                raise ConfigError(path, ["field `kind`: missing or unknown; a rig file has "
                                         "kind = 'simulated' | 'bench', a profile kind = 'sinusoid'"])
        except ConfigError as exc:
            bad += 1
            click.echo(str(exc), err=True)
    if bad:
        sys.exit(EXIT_BAD_INPUT)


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
        out = [{"name": r["name"], "kind": r["kind"], "motion": r["motion"],
                "frequency": r["frequency_hz"], "amplitude": r["amplitude_pp_deg"],
                "frequency_unit": "Hz", "amplitude_unit": "deg peak-to-peak"} for r in rows]
        click.echo(json.dumps(out))
        return
    click.echo(f"{'name':<14} {'kind':<9} {'motion':<6} {'freq Hz':>8} {'amp deg p-p':>12}")
    for r in rows:
        click.echo(f"{r['name']:<14} {r['kind']:<9} {r['motion']:<6} {r['frequency_hz']:>8g} "
                   f"{r['amplitude_pp_deg']:>12g}")


if __name__ == "__main__":
    main()

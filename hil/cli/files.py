"""``hil check`` and ``hil profiles``: the data files, validated and listed without touching hardware."""

from __future__ import annotations

import json
import os
import sys

import click

from hil.cli import options as opt

from hil.config.rig_kinds import RIG_KINDS, rig_templates
from hil.config.validation import ConfigError, read_toml, validate
from hil.cli.common import (
    EXIT_BAD_INPUT,
    fail,
    default_rig_path,
)


def _classify(data: dict) -> str:
    if "axes" in data or data.get("kind") in RIG_KINDS:  # the registered rig kinds
        return "rig"
    if "group" in data:
        return "campaign"
    from hil.profiles.loader import PROFILE_KINDS

    if data.get("kind") in PROFILE_KINDS:
        return "profile"
    if "faults" in data:
        return "faults"
    return "unknown"


@click.command()
@click.argument("files", nargs=-1, required=True, type=opt.FILE)
@opt.rig("Rig whose motion-platform envelope profiles are checked against.")
@opt.as_json(
    'Print one JSON object: {"ok": ..., "files": [{"path", "kind", "ok", "what", "problems", ...}]}.'
)
def check(files, rig_path, as_json):
    """Validate rig, profile, campaign and fault files without touching any hardware.

    Profiles are also checked against the motion-platform envelope of --rig (default: the
    simulated rig, which has none); an excess is reported and counts as a failure. A campaign
    is dry-run: its rig (or --rig), controllers, profiles and envelope, every run listed.
    """
    rigs = _EnvelopeRig(rig_path)
    if rig_path is not None:
        rigs.get()  # a bad --rig is the command's error, before any file
    results: list[dict] = []
    for path in files:
        r: dict = {"path": str(path), "kind": None, "ok": True, "what": "", "problems": []}
        results.append(r)
        try:
            data = read_toml(path)
            r["kind"] = _classify(data)
            _CHECKS[r["kind"]](path, data, r, rigs)
        except ConfigError as exc:
            r["ok"] = False
            r["problems"] = list(exc.problems)
            r["message"] = str(exc)
        if not as_json:
            _echo_check(r)
    ok = all(r["ok"] for r in results)
    if as_json:
        click.echo(json.dumps({"ok": ok, "files": results}))
    if not ok:
        sys.exit(EXIT_BAD_INPUT)


class _EnvelopeRig:
    """The --rig file (default: the simulated rig), loaded when a profile or a fault plan needs
    it; a bad one is the command's error."""

    def __init__(self, path) -> None:
        self.path, self._rig = path, None

    def get(self):
        if self._rig is None:
            from hil.config.rigfile import load_rig

            try:
                self._rig = load_rig(self.path or default_rig_path())
            except ConfigError as exc:
                fail(str(exc), file=exc.path, problems=exc.problems)
        return self._rig


def _check_rig(path, data: dict, r: dict, rigs: _EnvelopeRig) -> None:
    from hil.config.rigfile import RigFile

    spec = validate(RigFile, data, path)
    r["what"] = f"{spec.kind} rig {spec.name!r}"


def _check_profile(path, data: dict, r: dict, rigs: _EnvelopeRig) -> None:
    from hil.profiles.envelope import check_envelope
    from hil.profiles.loader import load_profile

    prof = load_profile(path)
    prof.check_readable()  # reads its recording / draws its motion as a run would
    erig = rigs.get()
    platform = erig.spec.platform
    violations = check_envelope(prof, platform)
    if violations:
        r["ok"] = False
        r["what"] = f"profile {prof.name!r} exceeds the motion platform of {erig.path}"
        r["problems"] = violations
        return
    where = (
        f" (inside {erig.path}'s envelope)"
        if platform
        else f" (no platform envelope checked: {erig.path} has no [platform])"
    )
    r["what"] = f"{prof.kind} profile {prof.name!r}{where}"
    r["envelope_checked"] = platform is not None


def _check_campaign(path, data: dict, r: dict, rigs: _EnvelopeRig) -> None:
    from hil.campaign.spec import load_campaign

    checked = load_campaign(path, rigs.path)
    r["what"] = (
        f"campaign {checked.campaign.name!r}, {len(checked.runs)} runs on "
        f"{checked.rig.path} ({checked.rig.spec.kind})"
    )
    r["runs"] = len(checked.runs)
    notes = []
    sweep = checked.campaign.sweep
    if sweep is not None:
        n_rej = len(checked.rejected)
        notes.append(
            f"sweep: {sweep.samples} samples ({sweep.method}, seed {sweep.seed}) "
            f"of {len(sweep.parameter)} parameters; {n_rej} rejected"
        )
        notes += [f"rejected sample {k}: {why}" for k, why in list(checked.rejected.items())[:5]]
        r["rejected_samples"] = n_rej
    for name, violations in checked.envelope.items():
        notes.append(
            f"note: {name} exceeds the platform envelope (allowed by "
            f"allow_envelope): " + "; ".join(violations)
        )
    r["notes"] = notes


def _check_faults(path, data: dict, r: dict, rigs: _EnvelopeRig) -> None:
    from hil.config.faults import FaultPlan, check_rig_kind

    plan = validate(FaultPlan, data, path)
    if rigs.path is not None:  # what that rig kind can inject
        check_rig_kind(plan, rigs.get().spec.kind, path)
    r["what"] = f"fault plan with {len(plan.faults)} faults"


def _check_unknown(path, data: dict, r: dict, rigs: _EnvelopeRig) -> None:
    from hil.profiles.loader import PROFILE_KINDS

    raise ConfigError(
        path,
        [
            "field `kind`: missing or unknown; a rig file has kind = "
            f"{' | '.join(repr(k) for k in RIG_KINDS.names())}, a profile kind = "
            f"{' | '.join(repr(k) for k in PROFILE_KINDS.names())}, a "
            "campaign [[group]], a fault plan [[faults]]"
        ],
    )


_CHECKS = {  # what _classify says a file is: how it is checked
    "rig": _check_rig,
    "profile": _check_profile,
    "campaign": _check_campaign,
    "faults": _check_faults,
    "unknown": _check_unknown,
}


def _echo_check(r: dict) -> None:
    if r["ok"]:
        click.echo(f"ok  {r['path']}: {r['what']}")
        for note in r.get("notes", []):
            click.echo(f"    {note}")
    elif "message" in r:
        click.echo(r["message"], err=True)
    else:
        click.echo(f"{r['path']}: {r['what']}:", err=True)
        for v in r["problems"]:
            click.echo(f"  - {v}", err=True)


@click.command("profiles")
@opt.as_json()
def list_profiles(as_json):
    """List the shipped disturbance profiles."""
    from hil.profiles.loader import load_profile, profile_files
    from hil.profiles.profile import Profile

    rows = []
    try:
        for path in profile_files():
            prof: Profile = load_profile(path)
            rows.append(prof.summary())
    except ConfigError as exc:
        fail(str(exc))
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


@click.group("rig")
def rig_group():
    """Rig files: start your own from a shipped one."""


@rig_group.command("new")
@click.option(
    "--from",
    "template",
    type=opt.LiveChoice(lambda: list(rig_templates()), "template"),
    default="bench",
    show_default=True,
    help="The shipped rig file to start from (profiles/rigs/NAME.toml).",
)
@click.option("--force", is_flag=True, help="Replace OUT if it exists.")
@click.argument("out", type=opt.FILE)
def rig_new(template, force, out):
    """Write a commented rig file to OUT from a shipped one, to edit for your rig
    (docs/bench-bring-up.md says what goes where), and check it."""
    import datetime as _dt

    from hil.config.paths import profiles_dir
    from hil.config.rigfile import load_rig

    src = profiles_dir() / "rigs" / f"{template}.toml"
    if any(ord(c) < 32 or ord(c) == 127 for c in str(out)) or out.suffix != ".toml":
        fail(
            f"hil rig new: OUT = {str(out)!r}: allowed a file name ending in .toml, without "
            "control characters (newlines, tabs)",
            file=str(out),
        )
    if out.exists() and not force:
        fail(f"hil rig new: {out} exists (--force replaces it)", file=str(out))
    head = (
        f"# Your rig file, from {src.name} by `hil rig new` on "
        f"{_dt.date.today().isoformat()}.\n"
        "# Edit it for your rig, top to bottom (docs/bench-bring-up.md: the calibration sheet,\n"
        "# DAQ device and channels, serial port and frame, envelope, safety limits), then run\n"
        f"# `hil check {out}` after every change.\n\n"
    )
    tmp = out.with_name(f".{out.name}.tmp")
    try:  # whole or not at all: a failed write (a full disk) leaves nothing to say "exists"
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(head + src.read_text())
        os.replace(tmp, out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        fail(f"hil rig new: cannot write {out} ({exc.strerror or exc})", file=str(out))
    try:
        rig = load_rig(out)  # a template that does not load is a bug of ours: exit 2 names it
    except ConfigError:
        out.unlink(missing_ok=True)
        raise
    click.echo(
        f"wrote {out}: {rig.spec.kind} rig '{rig.spec.name}' (from {src}); next: hil check {out}"
    )

"""Campaign files (``profiles/campaigns/*.toml``): axes x controllers x profiles x seeds, as data.

A campaign names a rig file, a duration and settling time per run, the seeds, and groups of
axes x controllers x profiles (a group per axis pairs azimuth with yaw profiles and elevation
with pitch profiles, as thesis 3.5 does). :func:`load_campaign` validates everything a run would
need - controllers known and configured in the rig, profiles found and inside the rig's platform
envelope, durations - and fails with messages naming the file and the field before any run
starts. :meth:`Campaign.runs` expands it into independent :class:`CampaignRun` jobs.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, PrivateAttr, model_validator

from hil.campaign.sweep import SweepSpec, check_paths, frozen, rejection_fast, sample_values

from hil.config.controllers import ControllerName, missing_table
from hil.profiles.envelope import check_envelope
from hil.config.paths import profiles_dir
from hil.profiles.loader import find_profile
from hil.config.model import StrictModel
from hil.config.rigfile import LoadedRig, load_rig
from hil.thesis import REFERENCES
from hil.config.validation import ConfigError, load_model


class CampaignGroup(StrictModel):
    axes: Annotated[list[Literal["az", "el"]], Field(min_length=1)]
    controllers: Annotated[list[ControllerName], Field(min_length=1)]
    profiles: Annotated[list[Annotated[str, Field(min_length=1)]], Field(min_length=1)]
    duration_s: Annotated[float, Field(gt=0, le=86400)] | None = None
    settle_s: Annotated[float, Field(ge=0, le=86400)] | None = None


class ValidationSpec(StrictModel):
    """How the report judges the cells against the reference table: the tolerance on the
    ratio, the Table 3.1 frequencies whose cells the rig's designs were calibrated on (fits,
    not predictions), and what the rig's margins alone allow (``hil design --band``), in words."""

    tolerance: Annotated[float, Field(gt=0, le=1)] = 0.30
    calibrated_hz: list[Annotated[float, Field(gt=0, le=1000)]] = []
    band: str = ""


class Campaign(StrictModel):
    """A test campaign. ``rig`` is a rig file name in ``profiles/rigs/`` or a path (relative to
    the campaign file); ``reference`` names the thesis table the report compares with."""

    name: Annotated[str, Field(min_length=1)]
    description: str = ""
    rig: Annotated[str, Field(min_length=1)] = "simulated"
    duration_s: Annotated[float, Field(gt=0, le=86400)] = 20.0
    settle_s: Annotated[float, Field(ge=0, le=86400)] = 1.0
    seeds: Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=1)] = [1]
    reference: Literal["table-3.2", "table-4.2", "none"] = "none"
    allow_envelope: bool = False
    log: Literal["full", "summary", "none"] = "full"
    group: Annotated[list[CampaignGroup], Field(min_length=1)]
    sweep: SweepSpec | None = None
    validation: ValidationSpec = ValidationSpec()
    _source: Path | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _settle(self) -> Campaign:
        for i, g in enumerate(self.group):
            d = g.duration_s or self.duration_s
            s = self.settle_s if g.settle_s is None else g.settle_s
            if s >= d:
                raise ValueError(f"group[{i}]: settle_s = {s} must be below duration_s = {d}")
        return self

    def rig_path(self) -> Path:
        p = Path(self.rig)
        if p.suffix != ".toml":
            return profiles_dir() / "rigs" / f"{self.rig}.toml"
        if not p.is_absolute() and self._source is not None:
            return self._source.parent / p
        return p

    def runs(self) -> list[CampaignRun]:
        """Every run in campaign order: group, axis, controller, profile, seed."""
        rig = str(self.rig_path().resolve())
        out = []
        for g in self.group:
            for axis in g.axes:
                for controller in g.controllers:
                    for profile in g.profiles:
                        for seed in self.seeds:
                            out.append(
                                CampaignRun(
                                    axis=axis,
                                    controller=controller,
                                    profile=profile,
                                    seed=seed,
                                    duration_s=g.duration_s or self.duration_s,
                                    settle_s=self.settle_s if g.settle_s is None else g.settle_s,
                                    rig_path=rig,
                                    allow_envelope=self.allow_envelope,
                                    log=self.log,
                                )
                            )
        return out


@dataclass(frozen=True)
class CampaignRun:
    """One independent job of a campaign: everything a worker needs, picklable and hashable."""

    axis: str
    controller: str
    profile: str
    seed: int
    duration_s: float
    settle_s: float
    rig_path: str
    allow_envelope: bool = False
    log: str = "full"  # full: MCAP per run; summary: result and a decimated error trace; none
    sample: int | None = None  # sweep sample index
    overrides: tuple[tuple[str, Any], ...] = ()  # sweep: (rig-file path, value), lists as tuples
    draws: tuple[tuple[str, Any], ...] = ()  # sweep: (parameter, its draw: scale factor or value)

    @property
    def profile_name(self) -> str:
        """The profile's name: as given, or its file name without ``.toml`` for a path."""
        name = Path(self.profile).name
        return name[:-5] if name.endswith(".toml") else name

    @property
    def run_id(self) -> str:
        base = f"{self.axis}-{self.controller}-{self.profile_name}-seed{self.seed}"
        return base if self.sample is None else f"{base}-sample{self.sample:05d}"

    def key(self, rig_digest: str) -> str:
        """Identity for ``--resume``: the run's parameters and the rig file's content."""
        blob = json.dumps(asdict(self) | {"rig": rig_digest}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def file_digest(path: Path | str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


@dataclass
class CheckedCampaign:
    campaign: Campaign
    path: Path
    rig: LoadedRig
    runs: list[CampaignRun]
    envelope: dict[str, list[str]]  # profile -> violations (only when allow_envelope)
    rejected: dict[int, str] = field(default_factory=dict)  # sweep sample -> why it cannot run


def load_campaign(path: Path | str, rig_override: Path | str | None = None) -> CheckedCampaign:
    """Load and fully check a campaign (nothing runs); ConfigError names file and field."""
    p = Path(path)
    camp = load_model(Campaign, p)
    camp._source = p
    if camp.name != p.stem:
        raise ConfigError(p, [f"field `name` = {camp.name!r}: must equal the file name {p.stem!r}"])
    if rig_override is not None:
        camp = camp.model_copy(update={"rig": str(Path(rig_override).resolve())})
        camp._source = p
    rig_path = camp.rig_path()
    if not rig_path.exists():
        raise ConfigError(p, [f"field `rig` = {camp.rig!r}: no rig file {rig_path}"])
    rig = load_rig(rig_path)  # its own errors name the rig file
    problems: list[str] = []
    envelope: dict[str, list[str]] = {}
    for i, g in enumerate(camp.group):
        for j, ctl in enumerate(g.controllers):
            why = missing_table(rig.spec, ctl)
            if why:
                problems.append(
                    f"field `group.{i}.controllers.{j}` = {ctl!r}: the rig file {rig_path}: {why}"
                )
        for j, name in enumerate(g.profiles):
            ref = name
            if name.endswith(".toml") and not Path(name).is_absolute():
                ref = str(p.parent / name)
            try:
                prof = find_profile(ref)
                prof.check_readable()
                violations = check_envelope(prof, rig.spec.platform)
            except ConfigError as exc:
                problems.append(
                    f"field `group.{i}.profiles.{j}` = {name!r}: "
                    + "; ".join(exc.problems)
                    + f" ({exc.path})"
                )
                continue
            if violations:
                if camp.allow_envelope:
                    envelope[name] = violations
                else:
                    problems.append(
                        f"field `group.{i}.profiles.{j}` = {name!r}: outside the motion platform "
                        f"envelope of {rig_path}: "
                        + "; ".join(violations)
                        + " (allowed: inside [platform]; set allow_envelope = true to run anyway)"
                    )
    if problems:
        raise ConfigError(p, problems)
    runs = camp.runs()
    runs = [
        r
        if not r.profile.endswith(".toml") or Path(r.profile).is_absolute()
        else replace(r, profile=str((p.parent / r.profile).resolve()))
        for r in runs
    ]
    ids = [r.run_id for r in runs]
    dupes = sorted({i for i in ids if ids.count(i) > 1})
    if dupes:
        raise ConfigError(p, [f"runs listed twice: {', '.join(dupes)}"])
    rejected: dict[int, str] = {}
    if camp.sweep is not None:
        problems = check_paths(camp.sweep, rig.spec)
        if problems:
            raise ConfigError(p, problems)
        samples = sample_values(camp.sweep, rig.spec)
        swept = []
        for k, (values, draws) in enumerate(samples):  # sample-major: all configurations early
            why = rejection_fast(rig.spec, values)
            if why:
                rejected[k] = why
            overrides = tuple((path, frozen(v)) for path, v in values.items())
            swept += [
                replace(r, sample=k, overrides=overrides, draws=tuple(draws.items())) for r in runs
            ]
        runs = swept
    return CheckedCampaign(camp, p, rig, runs, envelope, rejected)


def reference_of(camp: Campaign) -> str | None:
    return camp.reference if camp.reference in REFERENCES else None

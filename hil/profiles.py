"""Disturbance profiles (``profiles/disturbances/*.toml``) and the base motion they describe.

A profile is data: motion of the platform base in 6 DOF, rotations about the axes' centre and
translations (thesis 3.5, Table 3.1: yaw for azimuth tests, pitch for elevation tests).
:meth:`DisturbanceProfile.base_arrays` is its form for the software plant; on the bench the same
profile drives the motion platform.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, model_validator

from hil.plant import BaseMotionArrays
from hil.rigfile import StrictModel
from hil.units import DEG
from hil.validation import ConfigError, load_model

MOTIONS = ("yaw", "pitch", "roll", "surge", "sway", "heave")
"""Base DOFs in the plant's order: rotations about the axes' centre, then translations."""
ROTATIONS = MOTIONS[:3]

Motion = Literal["yaw", "pitch", "roll", "surge", "sway", "heave"]


class SineComponent(StrictModel):
    motion: Motion
    frequency_hz: Annotated[float, Field(gt=0, le=200)]
    amplitude_pp: Annotated[float, Field(gt=0, le=100,
                                         description="peak-to-peak; deg for rotations, m for translations")]
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0


class DisturbanceProfile(StrictModel):
    """A base-motion profile. ``sinusoid``: one DOF (Table 3.1); ``sines``: a sum of components."""

    name: Annotated[str, Field(min_length=1)]
    kind: Literal["sinusoid", "sines"]
    motion: Motion | None = None
    frequency_hz: float | None = Field(default=None, gt=0, le=200)
    amplitude_pp_deg: float | None = Field(default=None, gt=0, le=90, description="peak-to-peak, degrees")
    amplitude_pp_m: float | None = Field(default=None, gt=0, le=10, description="peak-to-peak, metres")
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    components: list[SineComponent] = []
    description: str = ""

    @model_validator(mode="after")
    def _shape(self) -> DisturbanceProfile:
        if self.kind == "sinusoid":
            if self.motion is None or self.frequency_hz is None:
                raise ValueError("a sinusoid profile needs motion and frequency_hz")
            rot = self.motion in ROTATIONS
            if rot and self.amplitude_pp_deg is None:
                raise ValueError(f"a {self.motion} sinusoid needs amplitude_pp_deg")
            if not rot and self.amplitude_pp_m is None:
                raise ValueError(f"a {self.motion} sinusoid needs amplitude_pp_m")
            if self.components:
                raise ValueError("a sinusoid profile takes no components (use kind = 'sines')")
        elif not self.components:
            raise ValueError("a sines profile needs at least one entry in components")
        return self

    def sines(self) -> list[SineComponent]:
        if self.kind == "sines":
            return list(self.components)
        amp = self.amplitude_pp_deg if self.motion in ROTATIONS else self.amplitude_pp_m
        return [SineComponent(motion=self.motion, frequency_hz=self.frequency_hz,
                              amplitude_pp=amp, phase_deg=self.phase_deg)]

    def base_arrays(self) -> BaseMotionArrays:
        """The profile in SI for the software plant (rad for rotations, m for translations)."""
        comps = []
        for c in self.sines():
            dof = MOTIONS.index(c.motion)
            scale = DEG if dof < 3 else 1.0
            comps.append((dof, 0.5 * c.amplitude_pp * scale, 2 * math.pi * c.frequency_hz,
                          c.phase_deg * DEG))
        return BaseMotionArrays(comps)

    def summary(self) -> dict:
        first = self.sines()[0]
        return {
            "name": self.name,
            "kind": self.kind,
            "motion": first.motion if self.kind == "sinusoid" else "+".join(
                sorted({c.motion for c in self.components})),
            "frequency_hz": first.frequency_hz,
            "amplitude_pp": first.amplitude_pp,
            "amplitude_unit": "deg" if first.motion in ROTATIONS else "m",
        }


def at_rest() -> BaseMotionArrays:
    """No base motion (identification at rest)."""
    return BaseMotionArrays([])


def profiles_dir(start: Path | None = None) -> Path:
    """The shipped ``profiles/`` folder: $HIL_PROFILES, ./profiles, or the source checkout's."""
    env = os.environ.get("HIL_PROFILES")
    if env:
        return Path(env)
    cwd = Path.cwd() / "profiles"
    if (cwd / "rigs").is_dir():
        return cwd
    return Path(__file__).resolve().parent.parent / "profiles"


def profile_files() -> list[Path]:
    return sorted((profiles_dir() / "disturbances").glob("*.toml"))


def load_profile(path: Path | str) -> DisturbanceProfile:
    p = Path(path)
    prof = load_model(DisturbanceProfile, p)
    if prof.name != p.stem:
        raise ConfigError(p, [f"field `name` = {prof.name!r}: must equal the file name {p.stem!r}"])
    return prof


def find_profile(name_or_path: str) -> DisturbanceProfile:
    """A profile by name (``yaw-1hz``) from the shipped folder, or by path to a TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return load_profile(p)
    candidate = profiles_dir() / "disturbances" / f"{name_or_path}.toml"
    if not candidate.exists():
        known = ", ".join(f.stem for f in profile_files())
        raise ConfigError(candidate, [f"no profile named {name_or_path!r} (known: {known})"])
    return load_profile(candidate)

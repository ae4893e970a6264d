"""Disturbance profiles (``profiles/disturbances/*.toml``) and the base motion they describe.

A profile is data: a base rotation of the motion platform about the axes' centre (thesis 3.5,
Table 3.1: yaw for azimuth tests, pitch for elevation tests). :class:`SinusoidBaseMotion` is the
pure evaluation used by the software plant; on the bench the same profile drives the platform.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field

from hil.rigfile import StrictModel
from hil.units import DEG
from hil.validation import ConfigError, load_model

MOTIONS = ("yaw", "pitch", "roll")


class DisturbanceProfile(StrictModel):
    name: Annotated[str, Field(min_length=1)]
    kind: Literal["sinusoid"]
    motion: Literal["yaw", "pitch", "roll"]
    frequency_hz: Annotated[float, Field(gt=0, le=200)]
    amplitude_pp_deg: Annotated[float, Field(gt=0, le=90, description="peak-to-peak, degrees")]
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    description: str = ""

    def base_motion(self) -> SinusoidBaseMotion:
        return SinusoidBaseMotion(
            MOTIONS.index(self.motion),
            0.5 * self.amplitude_pp_deg * DEG,
            self.frequency_hz,
            self.phase_deg * DEG,
        )

    def summary(self) -> dict:
        return {
            "name": self.name,
            "kind": self.kind,
            "motion": self.motion,
            "frequency_hz": self.frequency_hz,
            "amplitude_pp_deg": self.amplitude_pp_deg,
        }


class SinusoidBaseMotion:
    """Base rotation ``A sin(2 pi f t + phi)`` about one Euler axis (yaw, pitch or roll)."""

    def __init__(self, euler_index: int, amplitude_rad: float, frequency_hz: float, phase_rad: float):
        self.euler_index = euler_index
        self.amplitude = amplitude_rad
        self.omega = 2.0 * math.pi * frequency_hz
        self.phase = phase_rad

    def euler(self, t: float, out: list[float]) -> None:
        """Fill ``out`` with [yaw, pitch, roll, their rates, their accelerations] at time t."""
        w = self.omega
        arg = w * t + self.phase
        s = math.sin(arg)
        c = math.cos(arg)
        a = self.amplitude
        for j in range(9):
            out[j] = 0.0
        i = self.euler_index
        out[i] = a * s
        out[3 + i] = a * w * c
        out[6 + i] = -a * w * w * s


class AtRest:
    """No base motion (identification at rest)."""

    def euler(self, t: float, out: list[float]) -> None:
        for j in range(9):
            out[j] = 0.0


class DelayedStart:
    """A base motion that holds still until ``start_s``, then runs from its own t = 0."""

    def __init__(self, motion, start_s: float) -> None:
        self.motion = motion
        self.start_s = start_s

    def euler(self, t: float, out: list[float]) -> None:
        if t < self.start_s:
            for j in range(9):
                out[j] = 0.0
        else:
            self.motion.euler(t - self.start_s, out)


def profiles_dir(start: Path | None = None) -> Path:
    """The shipped ``profiles/`` folder: $HIL_PROFILES, ./profiles, or the source checkout's."""
    import os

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

"""``sinusoid``: one DOF at one frequency (Table 3.1's tests: yaw for azimuth, pitch for
elevation), starting at zero displacement."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from hil.profiles.kinds.amplitude import OneMotion
from hil.profiles.profile import Profile, SineComponent


class SinusoidProfile(Profile, OneMotion):
    kind: Literal["sinusoid"]
    frequency_hz: Annotated[float, Field(gt=0, le=200)]
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0

    def sines(self) -> list[SineComponent]:
        return [
            SineComponent(
                motion=self.motion,
                frequency_hz=self.frequency_hz,
                amplitude_pp=self.amplitude_pp(),
                phase_deg=self.phase_deg,
            )
        ]

    def motions(self) -> list[str]:
        return [self.motion]

    def summary(self) -> dict:
        return super().summary() | {
            "frequency_hz": self.frequency_hz,
            "amplitude_pp": self.amplitude_pp(),
        }

"""``burst``: a profile kind defined outside ``hil/`` (CONTRIBUTING.md's recipe): ``cycles``
periods of a sine in one DOF, tapered in and out over one period each, then still; tabulated
every TABLE_DT like the built-in chirp."""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from hil.profiles.kinds.amplitude import OneMotion
from hil.profiles.profile import Profile, unit_scale
from hil.profiles.tables import FINE_DT, table, taper


class BurstProfile(Profile, OneMotion):
    kind: Literal["burst"]
    frequency_hz: Annotated[float, Field(gt=0, le=50)]
    cycles: Annotated[int, Field(ge=2, le=1000)]

    def tables(self) -> dict[str, np.ndarray]:
        period = 1.0 / self.frequency_hz
        t = np.arange(int(round(self.cycles * period / FINE_DT)) + 1) * FINE_DT
        amp = 0.5 * self.amplitude_pp() * unit_scale(self.motion)
        pos = amp * np.sin(2 * math.pi * self.frequency_hz * t) * taper(t.size, FINE_DT, period)
        return {self.motion: table(pos)}

    def motions(self) -> list[str]:
        return [self.motion]

    def summary(self) -> dict:
        return super().summary() | {
            "frequency_hz": self.frequency_hz,
            "amplitude_pp": self.amplitude_pp(),
        }


PROFILE = """name = "{name}"
kind = "burst"
motion = "yaw"
frequency_hz = 2.0
amplitude_pp_deg = 4.0
cycles = 6
"""
"""A burst profile file's text (2 Hz, 4 deg peak to peak, six periods)."""

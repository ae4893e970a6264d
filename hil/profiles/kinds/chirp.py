"""``chirp``: one DOF swept from ``f_start_hz`` to ``f_end_hz`` over ``sweep_s`` (instantaneous
frequency linear or exponential in time), peak-to-peak amplitude as a sinusoid's, tapered in and
out over ``taper_s`` and held still after its end."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from hil import portable_math as pm
from hil.profiles.kinds.amplitude import OneMotion
from hil.profiles.profile import Profile, unit_scale
from hil.profiles.tables import FINE_DT, table, taper


def chirp_table(
    amplitude: float,
    f_start_hz: float,
    f_end_hz: float,
    sweep_s: float,
    law: str = "linear",
    taper_s: float = 0.5,
) -> np.ndarray:
    """A swept sine of half-amplitude ``amplitude`` from f_start to f_end over sweep_s
    (instantaneous frequency linear or exponential in time), tapered at both ends."""
    dt = FINE_DT
    t = np.arange(int(round(sweep_s / dt)) + 1) * dt
    phase: np.ndarray
    if law == "linear":
        phase = 2 * np.pi * (f_start_hz * t + 0.5 * (f_end_hz - f_start_hz) * t * t / sweep_s)
    elif law == "log":
        k = f_end_hz / f_start_hz
        if abs(k - 1.0) < 1e-12:
            phase = 2 * np.pi * f_start_hz * t
        else:
            phase = 2 * np.pi * f_start_hz * sweep_s / pm.log(k) * (pm.power(k, t / sweep_s) - 1.0)
    else:
        raise ValueError(f"law = {law!r}: allowed 'linear' or 'log'")
    pos = amplitude * pm.sin(phase) * taper(t.size, dt, taper_s)
    return table(pos)


class ChirpProfile(Profile, OneMotion):
    kind: Literal["chirp"]
    f_start_hz: Annotated[float, Field(gt=0, le=200)]
    f_end_hz: Annotated[float, Field(gt=0, le=200)]
    sweep_s: Annotated[float, Field(ge=0.1, le=3600)]
    law: Literal["linear", "log"] = "linear"
    taper_s: Annotated[float, Field(ge=0, le=60)] = 0.5

    def tables(self) -> dict[str, np.ndarray]:
        amp = 0.5 * self.amplitude_pp() * unit_scale(self.motion)
        return {
            self.motion: chirp_table(
                amp, self.f_start_hz, self.f_end_hz, self.sweep_s, self.law, self.taper_s
            )
        }

    def motions(self) -> list[str]:
        return [self.motion]

    def summary(self) -> dict:
        return super().summary() | {"amplitude_pp": self.amplitude_pp()}

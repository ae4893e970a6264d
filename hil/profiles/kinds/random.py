"""``random``: band-limited Gaussian motion of one DOF, ``rms_deg`` / ``rms_m`` inside
``band_hz``, ``length_s`` long, reproducible from ``seed``; tapered in and out over
``taper_s`` and held still after its end."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from hil.profiles.profile import ROTATIONS, Motion, Profile, given, unit_scale
from hil.profiles.tables import FINE_DT, table, taper


def random_table(
    rms: float, band_hz: tuple[float, float], length_s: float, seed: int, taper_s: float = 0.5
) -> np.ndarray:
    """Gaussian motion with a flat spectrum inside ``band_hz`` and nothing outside, scaled to
    ``rms`` over the untapered part; reproducible from ``seed`` (numpy PCG64)."""
    dt = FINE_DT
    n = int(round(length_s / dt)) + 1
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(n, dt)
    spec = rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)
    spec[(f < band_hz[0]) | (f > band_hz[1])] = 0.0
    pos = np.fft.irfft(spec, n)
    scale = float(np.std(pos))
    if scale == 0.0:
        raise ValueError(f"band {band_hz} Hz holds no frequency of a {length_s} s record")
    pos *= rms / scale
    pos *= taper(n, dt, taper_s)
    return table(pos - pos[0])


class RandomProfile(Profile):
    kind: Literal["random"]
    motion: Motion
    rms_deg: float | None = Field(default=None, gt=0, le=45)
    rms_m: float | None = Field(default=None, gt=0, le=5)
    band_hz: tuple[Annotated[float, Field(ge=0, le=200)], Annotated[float, Field(gt=0, le=200)]]
    length_s: Annotated[float, Field(ge=1.0, le=3600)]
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    taper_s: Annotated[float, Field(ge=0, le=60)] = 0.5

    @model_validator(mode="after")
    def _rms_and_band(self) -> RandomProfile:
        rot = self.motion in ROTATIONS
        if rot and self.rms_deg is None:
            raise ValueError(f"a {self.motion} random profile needs rms_deg")
        if not rot and self.rms_m is None:
            raise ValueError(f"a {self.motion} random profile needs rms_m")
        if self.band_hz[0] >= self.band_hz[1]:
            raise ValueError(f"band_hz = {list(self.band_hz)}: allowed [low, high] with low < high")
        return self

    def tables(self) -> dict[str, np.ndarray]:
        rot = self.motion in ROTATIONS
        rms = given(self.rms_deg if rot else self.rms_m) * unit_scale(self.motion)
        return {
            self.motion: random_table(rms, self.band_hz, self.length_s, self.seed, self.taper_s)
        }

    def motions(self) -> list[str]:
        return [self.motion]

"""The amplitude fields a one-DOF kind takes: degrees for a rotation, metres for a translation."""

from __future__ import annotations

from pydantic import Field, model_validator

from hil.config.model import StrictModel
from hil.profiles.profile import ROTATIONS, Motion, given


class OneMotion(StrictModel):
    """One DOF and its peak-to-peak amplitude in that DOF's unit."""

    motion: Motion
    amplitude_pp_deg: float | None = Field(
        default=None, gt=0, le=90, description="peak-to-peak, degrees"
    )
    amplitude_pp_m: float | None = Field(
        default=None, gt=0, le=10, description="peak-to-peak, metres"
    )

    @model_validator(mode="after")
    def _amplitude_unit(self):
        kind = getattr(self, "kind", "profile")
        if self.motion in ROTATIONS and self.amplitude_pp_deg is None:
            raise ValueError(f"a {self.motion} {kind} needs amplitude_pp_deg")
        if self.motion not in ROTATIONS and self.amplitude_pp_m is None:
            raise ValueError(f"a {self.motion} {kind} needs amplitude_pp_m")
        return self

    def amplitude_pp(self) -> float:
        """Peak-to-peak amplitude in the motion's unit (deg or m)."""
        rot = self.motion in ROTATIONS
        return given(self.amplitude_pp_deg if rot else self.amplitude_pp_m)

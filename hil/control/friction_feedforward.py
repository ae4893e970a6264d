"""The bearing's Coulomb friction fed forward (beyond the thesis): the rig-file fields a
friction-compensated controller's table adds (``dob-ff``, ``sdf-ff``) and the law they build
(:class:`hil.control.laws.CoulombFrictionFeedforward`)."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, model_validator

from hil.config.model import StrictModel
from hil.control.laws import CoulombFrictionFeedforward


class FrictionFeedforwardFields(StrictModel):
    """The bearing's Coulomb friction fed forward, gated on the base's rate (beyond the thesis;
    hil.control.laws.CoulombFrictionFeedforward)."""

    coulomb_nm: Annotated[float, Field(ge=0, le=100, description="friction torque fed forward")]
    band_radps: Annotated[float, Field(gt=0, le=10, description="linear band of the sign")] = 1e-3
    lead_s: Annotated[float, Field(ge=0, le=0.01, description="rate extrapolation")] = 1e-3
    engage_radps: Annotated[
        float, Field(ge=0, le=10, description="base drives the bearing above")
    ] = 0.002
    release_radps: Annotated[
        float | None, Field(ge=0, le=10, description="and no longer below (default: half engage)")
    ] = None
    hold_s: Annotated[float, Field(gt=0, le=60, description="decay of the held peak rate")] = 2.0
    gate_hz: Annotated[float, Field(gt=0, le=500, description="low-pass of the base rate")] = 5.0
    ramp_s: Annotated[float, Field(ge=0, le=10, description="feedforward fade in/out")] = 0.05
    sign_hz: Annotated[float, Field(gt=0, le=500, description="base rate for the sign")] = 50.0
    align_s: Annotated[float, Field(ge=0, le=0.02, description="encoder rate delayed by")] = 0.0015

    @model_validator(mode="after")
    def _hysteresis(self) -> FrictionFeedforwardFields:
        if self.release_radps is not None and self.release_radps > self.engage_radps:
            raise ValueError(
                f"release_radps = {self.release_radps} must not exceed engage_radps = "
                f"{self.engage_radps}"
            )
        return self


def friction_feedforward(cfg: FrictionFeedforwardFields, dt: float) -> CoulombFrictionFeedforward:
    """The friction feedforward of a table with :class:`FrictionFeedforwardFields`."""
    return CoulombFrictionFeedforward(
        cfg.coulomb_nm,
        cfg.band_radps,
        cfg.lead_s,
        cfg.engage_radps,
        cfg.hold_s,
        dt,
        cfg.release_radps,
        cfg.gate_hz,
        cfg.ramp_s,
        cfg.sign_hz,
        cfg.align_s,
    )

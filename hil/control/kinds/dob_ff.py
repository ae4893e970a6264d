"""``dob-ff`` (beyond the thesis): ``dob`` plus the bearing's Coulomb friction fed forward from
the encoder (:mod:`hil.control.friction_feedforward`), the observer left with the model's error;
it runs the standard law while the base does not drive the bearing. Not linear: the loop model
gives its linear part's margins and no friction prediction."""

from __future__ import annotations

from typing import TYPE_CHECKING

from hil.config.controllers import ControllerTable
from hil.config.model import PerAxis
from hil.control.friction_feedforward import FrictionFeedforwardFields, friction_feedforward
from hil.control.kinds.dob import DobAxis, DobKind

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile
    from hil.control.laws import CoulombFrictionFeedforward


class DobFfAxis(DobAxis, FrictionFeedforwardFields):
    """``dob`` plus the bearing's Coulomb friction fed forward (beyond the thesis)."""


DobFfSpec = PerAxis[DobFfAxis]


class DobFfKind(DobKind):
    name = "dob-ff"
    rank = 5
    summary = "dob + Coulomb friction feedforward"
    reference = "beyond the thesis: dob plus model-based friction compensation"
    tables = (ControllerTable("dob_ff", DobFfSpec),)
    requires = ("standard", "dob_ff")
    linear = False
    table = "dob_ff"

    def _friction(self, spec: RigFile, axis: str, dt: float) -> CoulombFrictionFeedforward | None:
        return friction_feedforward(getattr(spec.controllers.dob_ff, axis), dt)


KIND = DobFfKind()

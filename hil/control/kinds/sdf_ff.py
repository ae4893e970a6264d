"""``sdf-ff`` (beyond the thesis): the state-derivative LQR with weights of its own (tuned at
PM >= 30 deg / GM >= 6 dB, angle and rate weights held at zero) plus the bearing's Coulomb
friction fed forward (:mod:`hil.control.friction_feedforward`). Not linear: the loop model
gives its linear part's margins and no friction prediction."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from hil.config.controllers import ControllerTable
from hil.config.model import PerAxis
from hil.control.friction_feedforward import FrictionFeedforwardFields, friction_feedforward
from hil.control.kind import ControllerKindBase
from hil.control.kinds.sdf_lqr import SdfLqrAxis, sdf_blocks, sdf_law, sdf_report_gains, sdf_space
from hil.control.laws import FrictionCompensated

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


class SdfFfAxis(SdfLqrAxis, FrictionFeedforwardFields):
    """``sdf-lqr`` weights of its own plus the bearing's Coulomb friction fed forward (beyond
    the thesis)."""


SdfFfSpec = PerAxis[SdfFfAxis]


class SdfFfKind(ControllerKindBase):
    name = "sdf-ff"
    rank = 6
    summary = "sdf-lqr + Coulomb friction feedforward"
    reference = "beyond the thesis: 2.4.4 plus model-based friction compensation"
    tables = (ControllerTable("sdf_ff", SdfFfSpec),)
    requires = ("standard", "sdf_ff")
    linear = False
    space = sdf_space("sdf_ff", ((20.0, 0.05), (20.0, 0.5)), False)

    def build(self, spec: RigFile, axis: str, dt: float) -> FrictionCompensated:
        law = sdf_law(spec, axis, dt, "sdf_ff")
        return FrictionCompensated(
            law, friction_feedforward(getattr(spec.controllers.sdf_ff, axis), dt)
        )

    def blocks(self, spec: RigFile, axis: str, gains: Any = None):
        return sdf_blocks(spec, axis, "sdf_ff")  # the friction feedforward is not linear

    def report_gains(self, ctl: Any) -> dict:
        return sdf_report_gains(ctl.law)


KIND = SdfFfKind()

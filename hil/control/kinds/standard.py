"""``standard``: the PII2 rate controller on the fused inertial rate (thesis 2.4.1, eq. 2.106).

Every other built-in kind starts from its ``[controllers.standard]`` gains and falls back to it.
Its design space: kp = J w_c, ki = kp w_c / ri, kv = kp (w_c / rv)^2 (design_hz, integral_ratio,
double_ratio); one design sets the standard's and the lte's margins (3.4.2).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import Field

from hil.config.controllers import ControllerTable
from hil.config.model import PerAxis, StrictModel
from hil.config.rigfile import torque_limit
from hil.control.design_space import DesignSpace, standard_gains
from hil.control.kind import ControllerKindBase, pii2_gains
from hil.control.laws import StandardController


if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


class PII2Gains(StrictModel):
    """Gains of eq. 2.106, (Kp s^2 + Ki s + Kv)/s^2 on the inertial rate error (SI)."""

    kp: Annotated[float, Field(gt=0, le=1e6, description="N m per rad/s")]
    ki: Annotated[float, Field(ge=0, le=1e9, description="N m per rad")]
    kv: Annotated[float, Field(ge=0, le=1e12, description="N m per rad s")]


StandardControllerSpec = PerAxis[PII2Gains]


def standard_law(spec: RigFile, axis: str, dt: float, gains: Any = None) -> StandardController:
    """The PII2 of ``[controllers.standard.<axis>]`` (or ``gains``) at the axis's torque limit."""
    return StandardController.from_gains(
        gains or getattr(spec.controllers.standard, axis), dt, torque_limit(spec, axis)
    )


def _start(spec: RigFile, axis: str) -> list[float]:
    g, J = getattr(spec.controllers.standard, axis), getattr(spec.axes, axis).inertia_kgm2
    wc = g.kp / J
    return [wc / (2 * math.pi), g.kp * wc / g.ki, wc / math.sqrt(g.kv / g.kp)]


def _apply(spec: RigFile, axis: str, x: dict) -> tuple[str, dict]:
    J = getattr(spec.axes, axis).inertia_kgm2
    return "standard", standard_gains(J, x["design_hz"], x["integral_ratio"], x["double_ratio"])


class StandardKind(ControllerKindBase):
    name = "standard"
    rank = 0
    summary = "PII2 rate loop on the fused rate"
    reference = "thesis 2.4.1, eq. 2.106"
    tables = (ControllerTable("standard", StandardControllerSpec, "required"),)
    requires = ("standard",)
    space = DesignSpace(
        ("design_hz", "integral_ratio", "double_ratio"),
        ((5.0, 150.0), (0.5, 20.0), (0.5, 60.0)),
        _start,
        _apply,
        "design_hz",
        ((50.0, 2.0, 3.0), (35.0, 1.5, 3.0), (40.0, 2.5, 4.0)),
        prefer={"integral_ratio": 2.5, "double_ratio": 4.0},
        scale={"design_hz": 1, "integral_ratio": 1, "double_ratio": 1},
    )

    @property
    def rows(self) -> tuple[str, ...]:
        return ("standard", "lte")  # the lte keeps the standard's gains (3.4.2)

    def build(self, spec: RigFile, axis: str, dt: float) -> StandardController:
        return standard_law(spec, axis, dt)

    def blocks(self, spec: RigFile, axis: str, gains: Any = None):
        import control
        import numpy as np

        from hil.control import blocks as B

        dt = spec.loop.period_s
        std = gains or getattr(spec.controllers.standard, axis)
        p = B.pii2(std.kp, std.ki, std.kv, dt)
        return control.ss(
            p.A, np.hstack([p.B, np.zeros((p.nstates, 1))]), -p.C, -np.hstack([p.D, [[0.0]]]), dt
        )

    def fallback_gains(self, spec: RigFile, axis: str) -> Any:
        return None

    def report_gains(self, ctl: Any) -> dict:
        return pii2_gains(ctl)

    def zero_damping(self, spec: RigFile, axis: str) -> float | None:
        g = getattr(spec.controllers.standard, axis)
        return g.ki / (2.0 * math.sqrt(g.kp * g.kv))


KIND = StandardKind()

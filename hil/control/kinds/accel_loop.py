"""``accel-loop``: the inner acceleration loop (thesis 2.4.3, eqs. 2.120-2.122).

An outer PII2 gives an acceleration reference, an inner PI on the measured acceleration gives
the torque: electronic inertia Ka = inertia_ratio * J, the outer PII2 the standard's rescaled by
(J + Ka)/(J Ka) so the rate loop keeps its shape (eq. 2.120), times outer_gain_scale, its ki and
kv times outer_integral_scale and outer_double_scale; an optional notch on the acceleration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import Field

from hil.config.controllers import ControllerTable
from hil.config.model import PerAxis, StrictModel
from hil.config.rigfile import torque_limit
from hil.control.design import accel_notch
from hil.control.design_space import DesignSpace, table_apply, table_start
from hil.control.kind import ControllerKindBase
from hil.control.kinds.standard import standard_law
from hil.control.laws import AccelerationLoopController

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


class AccelNotch(StrictModel):
    """A notch on an acceleration feedback at a structural resonance (0 Hz: none)."""

    accel_notch_hz: Annotated[float, Field(ge=0, le=5000, description="0 = none")] = 0.0
    accel_notch_q: Annotated[float, Field(gt=0, le=100)] = 2.0


class AccelLoopAxis(AccelNotch):
    """Inner acceleration loop (2.4.3): electronic inertia Ka = inertia_ratio * J; the outer
    PII2 is the standard design rescaled by (J + Ka)/(J Ka) so the rate loop keeps its shape
    (eq. 2.120), times outer_gain_scale; outer_integral_scale and outer_double_scale move its
    zeros (they multiply its ki and kv; 1: the standard's shape)."""

    inertia_ratio: Annotated[float, Field(gt=0, le=100)]
    inner_integral_hz: Annotated[float, Field(ge=0, le=1000)] = 5.0
    outer_gain_scale: Annotated[float, Field(gt=0, le=10)] = 1.0
    outer_integral_scale: Annotated[float, Field(gt=0, le=1000)] = 1.0
    outer_double_scale: Annotated[float, Field(gt=0, le=1000)] = 1.0


AccelLoopSpec = PerAxis[AccelLoopAxis]


@dataclass
class AccelLoopGains:
    kp: float
    ki: float
    kv: float
    ka: float
    kai: float
    notch: object = None


def accel_loop_gains(spec: RigFile, axis: str, dt: float | None = None) -> AccelLoopGains:
    """Inner-loop gain Ka = ratio * J; outer PII2 = standard * (J + Ka)/(J Ka) (eq. 2.120), its
    ki and kv times the table's outer_integral_scale and outer_double_scale; the notch
    discretized at ``dt`` (default the loop's period)."""
    cfg = getattr(spec.controllers.accel_loop, axis)
    J = getattr(spec.axes, axis).inertia_kgm2
    std = getattr(spec.controllers.standard, axis)
    ka = cfg.inertia_ratio * J
    scale = cfg.outer_gain_scale * (J + ka) / (J * ka)
    return AccelLoopGains(
        std.kp * scale,
        std.ki * scale * cfg.outer_integral_scale,
        std.kv * scale * cfg.outer_double_scale,
        ka,
        ka * 2 * np.pi * cfg.inner_integral_hz,
        accel_notch(cfg.accel_notch_hz, cfg.accel_notch_q, dt or spec.loop.period_s),
    )


_KNOBS = (
    "inertia_ratio",
    "outer_gain_scale",
    "inner_integral_hz",
    "outer_integral_scale",
    "outer_double_scale",
)


class AccelLoopKind(ControllerKindBase):
    name = "accel-loop"
    rank = 2
    summary = "inner acceleration loop (electronic inertia)"
    reference = "thesis 2.4.3, eqs. 2.120-2.122"
    tables = (ControllerTable("accel_loop", AccelLoopSpec),)
    requires = ("standard", "accel_loop")
    space = DesignSpace(
        _KNOBS,
        ((0.01, 5.0), (0.1, 5.0), (0.1, 100.0), (0.05, 20.0), (0.05, 20.0)),
        table_start("accel_loop", _KNOBS),
        table_apply("accel_loop"),
        "outer_gain_scale",
        ((0.1, 1.0, 5.0, 1.0, 1.0), (1.0, 1.0, 5.0, 1.0, 1.0), (0.3, 1.0, 20.0, 1.0, 1.0)),
        prefer={"outer_gain_scale": 1.0, "outer_integral_scale": 1.0, "outer_double_scale": 1.0},
        scale={"outer_gain_scale": 1},
    )

    def build(self, spec: RigFile, axis: str, dt: float) -> AccelerationLoopController:
        g = accel_loop_gains(spec, axis, dt)
        limit = torque_limit(spec, axis)
        std = standard_law(spec, axis, dt)
        return AccelerationLoopController(g.kp, g.ki, g.kv, g.ka, g.kai, dt, limit, std, g.notch)

    def blocks(self, spec: RigFile, axis: str, gains: Any = None):
        import control

        from hil.control import blocks as B

        dt = spec.loop.period_s
        g = accel_loop_gains(spec, axis)
        inner = B.pi(g.ka, g.kai, dt)
        parts = [
            B.named(B.pii2(g.kp, g.ki, g.kv, dt), dt, "w", "aref", "O"),
            B.named(B.notch(g.notch, dt), dt, "a", "af", "N"),
            B.gain([[1.0, 1.0]], dt, ["aref", "af"], "e", "s"),
            control.ss(inner.A, inner.B, -inner.C, -inner.D, dt, inputs="e", outputs="u", name="I"),
        ]
        return control.interconnect(parts, inputs=["w", "a"], outputs="u", dt=dt)

    def open_loop(self, spec: RigFile, axis: str, freq_hz, E, gains: Any = None):
        """At the outer controller's output, the inner loop closed (Figs 3.25-3.28)."""
        from hil.control import blocks as B

        dt = spec.loop.period_s
        w = 2 * np.pi * freq_hz
        g = accel_loop_gains(spec, axis)
        outer = B.response(B.pii2(g.kp, g.ki, g.kv, dt), w)
        inner = B.response(B.pi(g.ka, g.kai, dt), w)
        notch = B.sos_response(g.notch, freq_hz, dt)
        return outer * inner * E[0, 0] / (1.0 + inner * notch * E[1, 0])

    def report_gains(self, ctl: Any) -> dict:
        return {k: float(getattr(ctl, k)) for k in ("kp", "ki", "kv", "ka", "kai")}

    def zero_damping(self, spec: RigFile, axis: str) -> float | None:
        g = accel_loop_gains(spec, axis)
        return g.ki / (2.0 * math.sqrt(g.kp * g.kv))


KIND = AccelLoopKind()

"""``pi-rate``: a PI on the fused rate error (no double integral, no acceleration): a controller
kind defined outside ``hil/``, as CONTRIBUTING.md's recipe has it.

u = kp e + ki int e, e = rate_ref - rate, limited, with conditional integration. Its table
``[controllers.pi_rate.<axis>]`` holds kp and ki; its design space is the crossover frequency
and the integral zero's ratio (kp = J w_c, ki = kp w_c / ratio).
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import Field

from hil.config.controllers import ControllerTable
from hil.config.model import PerAxis, StrictModel
from hil.config.rigfile import torque_limit
from hil.control.design_space import DesignSpace
from hil.control.kind import ControllerKindBase, pii2_gains


class PiRateAxis(StrictModel):
    kp: Annotated[float, Field(gt=0, le=1e6, description="N m per rad/s")]
    ki: Annotated[float, Field(ge=0, le=1e9, description="N m per rad")]


class PiRateLaw:
    """u = kp e + ki int e (the integral held while the output is saturated outward)."""

    __slots__ = ("kp", "ki", "kv", "dt", "limit", "i1", "torque", "mode")

    def __init__(self, kp: float, ki: float, dt: float, limit: float) -> None:
        self.kp, self.ki, self.kv, self.dt, self.limit = kp, ki, 0.0, dt, limit
        self.i1 = self.torque = 0.0
        self.mode = 0

    def step(self, rate, accel=0.0, accel_valid=True, rate_ref=0.0, rel_angle=0.0) -> float:
        e = rate_ref - rate
        i1 = self.i1 + e * self.dt
        u = self.kp * e + self.ki * i1
        lim = self.limit
        if u > lim or u < -lim:
            if (u > 0.0) == (e > 0.0):
                i1 = self.i1
                u = self.kp * e + self.ki * i1
            u = max(-lim, min(lim, u))
        self.i1, self.torque = i1, u
        return u

    def reset(self) -> None:
        self.i1 = self.torque = 0.0

    def state(self) -> tuple[float, ...]:
        return (self.i1, self.torque)


def _start(spec, axis: str) -> list[float]:
    g, J = getattr(spec.controllers.pi_rate, axis), getattr(spec.axes, axis).inertia_kgm2
    wc = g.kp / J
    return [wc / (2 * math.pi), g.kp * wc / g.ki]


def _apply(spec, axis: str, x: dict) -> tuple[str, dict]:
    J = getattr(spec.axes, axis).inertia_kgm2
    wc = 2 * math.pi * x["design_hz"]
    return "pi_rate", {"kp": J * wc, "ki": J * wc * wc / x["integral_ratio"]}


class PiRateKind(ControllerKindBase):
    name = "pi-rate"
    summary = "PI on the rate error (a test plug-in)"
    reference = "beyond the thesis: a plug-in under tests/"
    tables = (ControllerTable("pi_rate", PerAxis[PiRateAxis]),)
    requires = ("pi_rate",)
    space = DesignSpace(
        ("design_hz", "integral_ratio"), ((2.0, 100.0), (1.0, 20.0)), _start, _apply, "design_hz"
    )

    def build(self, spec, axis: str, dt: float) -> PiRateLaw:
        g = getattr(spec.controllers.pi_rate, axis)
        return PiRateLaw(g.kp, g.ki, dt, torque_limit(spec, axis))

    def blocks(self, spec, axis: str, gains: Any = None):
        import control
        import numpy as np

        dt = spec.loop.period_s
        g = getattr(spec.controllers.pi_rate, axis)
        p = control.ss(
            control.tf(
                g.kp * np.array([1.0, -1.0]) + g.ki * dt * np.array([1.0, 0.0]), [1.0, -1.0], dt
            )
        )
        return control.ss(
            p.A, np.hstack([p.B, np.zeros((p.nstates, 1))]), -p.C, -np.hstack([p.D, [[0.0]]]), dt
        )

    def fallback_gains(self, spec, axis: str) -> Any:
        return None  # it has no fallback: it reads no acceleration

    def report_gains(self, ctl: Any) -> dict:
        return {k: v for k, v in pii2_gains(ctl).items() if k != "kv"}


KIND = PiRateKind()

RIG_TABLES = """
[controllers.pi_rate.az]
kp = 5.0
ki = 300.0

[controllers.pi_rate.el]
kp = 1.5
ki = 90.0
"""
"""The tables a rig file adds for it (crossover ~20 Hz on the shipped plant)."""

"""``dob`` (beyond the thesis): a disturbance observer (Ohnishi) with a low-order binomial Q
filter (Umeno and Hori) instead of the lte's 7th-order Butterworth, and a notch on the torque
command at the structural resonance; its PII2 is the standard's times gain_scale, its ki and kv
also times integral_scale and double_scale, and it falls back to that PII2 (so the tuner checks
the fallback's margins too)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import Field

from hil.config.controllers import ControllerTable
from hil.config.model import PerAxis, StrictModel
from hil.config.rigfile import torque_limit
from hil.control.design import accel_notch
from hil.control.design_space import DesignSpace, table_apply, table_start
from hil.control.kind import ControllerKindBase, pii2_gains
from hil.control.kinds.lte import lte_delay_ticks, observer_blocks, observer_open_loop
from hil.control.filter_sections import binomial_lowpass
from hil.control.laws import LoadTorqueController, StandardController

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile
    from hil.control.laws import CoulombFrictionFeedforward


class DobAxis(StrictModel):
    """Disturbance observer with a binomial Q filter and an output notch (beyond the thesis),
    on the standard PII2 times gain_scale, its ki and kv times integral_scale and double_scale."""

    q_filter_hz: Annotated[float, Field(gt=0, le=1000)]
    q_order: Annotated[int, Field(ge=1, le=4)] = 2
    gain_scale: Annotated[float, Field(gt=0, le=10)] = 1.0
    integral_scale: Annotated[float, Field(gt=0, le=1000, description="times the ki")] = 1.0
    double_scale: Annotated[float, Field(gt=0, le=1000, description="times the kv")] = 1.0
    output_notch_hz: Annotated[float, Field(ge=0, le=5000, description="0 = none")] = 0.0
    output_notch_q: Annotated[float, Field(gt=0, le=100)] = 1.0


DobSpec = PerAxis[DobAxis]


def binomial_q(hz: float, order: int, dt: float) -> np.ndarray:
    """Q(s) = 1/(tau s + 1)^order, tau = 1/(2 pi hz), by the bilinear transform, as sections.

    The low-order, non-overshooting Q filter of disturbance-observer practice (Umeno and Hori,
    IEEE Trans. Ind. Electron. 38(5), 1991): far less group delay than the thesis's Butterworth.
    """

    return binomial_lowpass(hz, order, 1.0 / dt)


def dob_parts(spec: RigFile, axis: str, dt: float, table: str = "dob"):
    """(scaled standard gains, Q sections, delay ticks, output notch sections) of ``dob``
    (``table="dob_ff"``: of ``dob-ff``); the PII2 is the standard's times gain_scale, its ki and
    kv also times integral_scale and double_scale."""
    cfg = getattr(getattr(spec.controllers, table), axis)
    std = getattr(spec.controllers.standard, axis)
    gains = type(std)(
        kp=std.kp * cfg.gain_scale,
        ki=std.ki * cfg.gain_scale * cfg.integral_scale,
        kv=std.kv * cfg.gain_scale * cfg.double_scale,
    )
    return (
        gains,
        binomial_q(cfg.q_filter_hz, cfg.q_order, dt),
        lte_delay_ticks(spec, dt),
        accel_notch(cfg.output_notch_hz, cfg.output_notch_q, dt),
    )


_KNOBS = ("q_filter_hz", "gain_scale", "integral_scale", "double_scale")
# other starting points, soft to stiff: the rig file's design may be unstable on a changed plant
# (a flat penalty Nelder-Mead cannot leave), e.g. the 1 kHz filter's gains at 5 kHz
_STARTS = ((30.0, 0.4, 1.0, 1.0), (80.0, 0.8, 1.0, 1.0), (150.0, 0.3, 1.0, 0.2))


def dob_space(table: str) -> DesignSpace:
    """A disturbance observer's space: its Q filter, and its PII2 (the standard's scaled, its
    zeros moved: the fallback law keeps the margins whatever the standard's shape)."""
    return DesignSpace(
        _KNOBS,
        ((5.0, 400.0), (0.1, 5.0), (0.05, 20.0), (0.01, 20.0)),
        table_start(table, _KNOBS),
        table_apply(table),
        "gain_scale",
        _STARTS,
    )


class DobKind(ControllerKindBase):
    name = "dob"
    rank = 4
    summary = "disturbance observer, binomial Q filter"
    reference = "beyond the thesis: 2.4.2's estimator as a disturbance observer"
    tables: tuple[ControllerTable, ...] = (ControllerTable("dob", DobSpec),)
    requires: tuple[str, ...] = ("standard", "dob")
    fallback_tuned = True
    table = "dob"

    def __init__(self) -> None:
        self.space = dob_space(self.table)

    def _friction(self, spec: RigFile, axis: str, dt: float) -> CoulombFrictionFeedforward | None:
        return None

    def build(self, spec: RigFile, axis: str, dt: float) -> LoadTorqueController:
        gains, q, delay, notch = dob_parts(spec, axis, dt, self.table)
        return LoadTorqueController(
            StandardController.from_gains(gains, dt, torque_limit(spec, axis)),
            getattr(spec.axes, axis).inertia_kgm2,
            q,
            delay,
            notch,
            self._friction(spec, axis, dt),
        )

    def _parts(self, spec: RigFile, axis: str) -> tuple:
        dt = spec.loop.period_s
        gains, q, ticks, notch = dob_parts(spec, axis, dt, self.table)
        return gains, q, ticks, notch, getattr(spec.axes, axis).inertia_kgm2, dt

    def blocks(self, spec: RigFile, axis: str, gains: Any = None):
        return observer_blocks(*self._parts(spec, axis))

    def open_loop(self, spec: RigFile, axis: str, freq_hz, E, gains: Any = None):
        g, q, ticks, notch, J, dt = self._parts(spec, axis)
        return observer_open_loop(g, q, ticks, notch, J, freq_hz, E, dt)

    def fallback_gains(self, spec: RigFile, axis: str) -> Any:
        return dob_parts(spec, axis, spec.loop.period_s, self.table)[0]

    def report_gains(self, ctl: Any) -> dict:
        return {"inertia": float(ctl.inertia)} | pii2_gains(ctl.std, "standard_")


KIND = DobKind()

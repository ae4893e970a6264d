"""``lte``: the standard PII2 plus the load torque estimator fed forward (thesis 2.4.2, eqs.
2.114-2.119): D^ = LPF(J alpha - G'_md T_m), u = u_std - D^, the low-pass a Butterworth of
scipy's order selection (``[controllers.lte]``), G'_md the measurement path's delay.

It keeps the standard's gains (3.4.2), so it has no design space of its own: the standard's
sets its margins. :func:`observer_blocks` and :func:`observer_open_loop` are shared with the
disturbance observers (``dob``, ``dob-ff``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import Field, model_validator

from hil.config.controllers import ControllerTable
from hil.config.model import StrictModel
from hil.control.kind import ControllerKindBase, pii2_gains
from hil.control.kinds.standard import standard_law
from hil.control.filter_sections import butterworth_lowpass
from hil.control.laws import LoadTorqueController

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


class LteSpec(StrictModel):
    """Load torque estimator low-pass (3.4.2): Butterworth by scipy's order selection."""

    passband_hz: Annotated[float, Field(gt=0, le=5000)] = 60.0
    stopband_hz: Annotated[float, Field(gt=0, le=5000)] = 120.0
    passband_ripple_db: Annotated[float, Field(gt=0, le=20)] = 3.0
    stopband_attenuation_db: Annotated[float, Field(gt=0, le=200)] = 40.0

    @model_validator(mode="after")
    def _order(self) -> LteSpec:
        if self.stopband_hz <= self.passband_hz:
            raise ValueError(
                f"stopband_hz = {self.stopband_hz} must exceed passband_hz = {self.passband_hz}"
            )
        return self


def lte_filter(spec: RigFile, dt: float) -> np.ndarray:
    """The load torque estimator's Butterworth low-pass (3.4.2) as second-order sections."""
    c = spec.controllers.lte
    return butterworth_lowpass(
        c.passband_hz, c.stopband_hz, c.passband_ripple_db, c.stopband_attenuation_db, 1.0 / dt
    )


def lte_delay_ticks(spec: RigFile, dt: float) -> float:
    """The estimator's model G'_md of the path from torque command to measured acceleration
    (2.117), as a delay in ticks: half a tick for the output's zero-order hold (its average
    delay), the drive's and the accelerometers' lags, and the accelerometers' transport delay."""
    pl = spec.plant
    if pl is None:
        return 0.0015 / dt + 0.5
    lag = pl.drive_time_constant_s
    if pl.accel_bandwidth_hz:
        lag += 1.0 / (2 * math.pi * pl.accel_bandwidth_hz)
    return (pl.accel_delay_s + lag) / dt + 0.5


def observer_blocks(gains: Any, fsos, ticks: float, nsos, inertia: float, dt: float):
    """[w^, a^] -> u of u = N(-(C w^) - F (J a^ - D u)): the PII2 ``gains``, the estimator's
    filter sections ``fsos``, the delay of ``ticks``, the output notch ``nsos`` (or None)."""
    import control

    from hil.control import blocks as B

    pii2, F, N = B.pii2(gains.kp, gains.ki, gains.kv, dt), B.sos(fsos, dt), B.notch(nsos, dt)
    parts = [
        B.named(pii2, dt, "w", "uc", "C"),
        B.named(F, dt, "fin", "dhat", "F"),
        B.named(B.delay(ticks, dt), dt, "u", "ud", "D"),
        B.gain([[inertia, -1.0]], dt, ["a", "ud"], "fin", "s1"),
        B.gain([[-1.0, -1.0]], dt, ["uc", "dhat"], "un", "s2"),
        B.named(N, dt, "un", "u", "N"),
    ]
    return control.interconnect(parts, inputs=["w", "a"], outputs="u", dt=dt)


def observer_open_loop(
    gains: Any, fsos, ticks: float, nsos, inertia: float, freq_hz, E, dt: float
) -> np.ndarray:
    """The loop at the speed controller's output with the estimator's loop closed (the thesis's
    "controlled system", Figs 3.25-3.28): C E_w N / (1 - N Q D + N Q J E_a)."""
    from hil.control import blocks as B

    w = 2 * np.pi * freq_hz
    C = B.response(B.pii2(gains.kp, gains.ki, gains.kv, dt), w)
    h = B.sos_response(fsos, freq_hz, dt)
    N = B.sos_response(nsos, freq_hz, dt)
    D = B.delay_response(ticks, w, dt)
    Ew, Ea = E[0, 0], E[1, 0]
    return C * Ew * N / (1.0 - N * h * D + N * h * inertia * Ea)


class LteKind(ControllerKindBase):
    name = "lte"
    rank = 1
    summary = "standard + load torque estimator"
    reference = "thesis 2.4.2, eqs. 2.114-2.119"
    tables = (ControllerTable("lte", LteSpec, "default"),)
    requires = ("standard", "lte")

    @property
    def space_of(self) -> str | None:
        return "standard"

    def build(self, spec: RigFile, axis: str, dt: float) -> LoadTorqueController:
        return LoadTorqueController(
            standard_law(spec, axis, dt),
            getattr(spec.axes, axis).inertia_kgm2,
            lte_filter(spec, dt),
            lte_delay_ticks(spec, dt),
        )

    def _parts(self, spec: RigFile, axis: str, gains: Any) -> tuple:
        dt = spec.loop.period_s
        std = gains or getattr(spec.controllers.standard, axis)
        J = getattr(spec.axes, axis).inertia_kgm2
        return std, lte_filter(spec, dt), lte_delay_ticks(spec, dt), None, J, dt

    def blocks(self, spec: RigFile, axis: str, gains: Any = None):
        return observer_blocks(*self._parts(spec, axis, gains))

    def open_loop(self, spec: RigFile, axis: str, freq_hz, E, gains: Any = None):
        std, fsos, ticks, nsos, J, dt = self._parts(spec, axis, gains)
        return observer_open_loop(std, fsos, ticks, nsos, J, freq_hz, E, dt)

    def report_gains(self, ctl: Any) -> dict:
        return {"inertia": float(ctl.inertia)} | pii2_gains(ctl.std, "standard_")


KIND = LteKind()

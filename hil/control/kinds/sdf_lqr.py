"""``sdf-lqr``: state-derivative-feedback LQR (thesis 2.4.4), done so that it is well posed.

The thesis's plant per axis, J omega' = u, with the state x = [int theta, theta, omega] and the
cost J = int (x'^T Q x' + u R u) dt, Q = diag(q_angle, q_rate, q_accel) on x' = [theta, omega,
alpha], is a standard LQR with cross term: x' = A x + B u gives

    x'^T Q x' + u R u = x^T (A^T Q A) x + 2 x^T (A^T Q B) u + u (R + B^T Q B) u,

i.e. Q' = A^T Q A, R' = R + B^T Q B, N = A^T Q B. A is singular, so the reciprocal-state-space
ARE (2.146) does not exist; and Q' = diag(0, q_angle, q_rate) leaves the int-theta mode (an
eigenvalue at 0) unpenalized, so not even this LQR has a stabilizing solution as it stands.
We add the weight q_integral on int theta, the smallest change that makes (A, Q') detectable;
the continuous Riccati equation (solved as python-control's ``lqr`` would, to 1e-9, by
Newton-Kleinman iteration in machine-independent arithmetic) gives the optimal u = -K_x x.

Pure derivative feedback u = -K_d x' cannot realize it: x' = [theta, omega, alpha] carries no
information on int theta (the only K_d with K_d (A - B K_x) = K_x is [0, 0, -J], for which
1 + K_d B = 0). The acceleration enters instead as the "electronic inertia" K_alpha (2.4.3):

    u = -(1 + K_alpha/J) K_x x - K_alpha alpha.

With the measured alpha = (u + D)/J this is u = -K_x x - K_alpha/(J + K_alpha) D: the design's
closed loop exactly (nominal poles unchanged, tested), and a disturbance is met at once by the
fraction K_alpha/(J + K_alpha) of itself. K_alpha = ratio * J comes from the rig file; the loop's
margins (with the sensor delays) bound it.

Its design space (shared with ``sdf-ff``): the integral weight as the Butterworth radius of the
triple integrator (``bandwidth_hz``), the electronic inertia, and the angle and rate weights
relative to the integral's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import Field

from hil import portable_math as pm
from hil.config.controllers import ControllerTable
from hil.config.model import PerAxis
from hil.config.rigfile import torque_limit
from hil.control.design import accel_notch
from hil.control.design_space import DesignSpace
from hil.control.kind import ControllerKindBase, pii2_gains
from hil.control.kinds.accel_loop import AccelNotch
from hil.control.kinds.standard import standard_law
from hil.control.laws import StateDerivativeController
from hil.portable_linalg import lyapunov, matmul

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


class SdfLqrAxis(AccelNotch):
    """Weights of the state-derivative LQR cost (2.132): angle, rate, acceleration, input, and
    the integral of angle that makes the problem well posed (hil.control.kinds.sdf_lqr)."""

    q_angle: Annotated[float, Field(ge=0, le=1e15, description="per rad^2")]
    q_rate: Annotated[float, Field(ge=0, le=1e15, description="per (rad/s)^2")]
    q_accel: Annotated[float, Field(ge=0, le=1e15, description="per (rad/s^2)^2")]
    q_integral: Annotated[float, Field(gt=0, le=1e18, description="per (rad s)^2")]
    r: Annotated[float, Field(gt=0, le=1e15, description="per (N m)^2")]
    inertia_ratio: Annotated[float, Field(ge=0, le=100, description="K_alpha / J")] = 0.0


SdfLqrSpec = PerAxis[SdfLqrAxis]


@dataclass
class SdfLqrDesign:
    k_x: np.ndarray  # optimal state feedback on [int theta, theta, omega]
    k_alpha: float  # electronic inertia, N m per rad/s^2
    poles: np.ndarray  # closed-loop poles of the design, rad/s
    A: np.ndarray
    B: np.ndarray

    @property
    def gains(self) -> np.ndarray:
        """[k_int, k_theta, k_omega, k_alpha] of u = -(k_int int theta + k_theta theta +
        k_omega omega + k_alpha alpha), i.e. (1 + K_alpha/J) K_x and K_alpha."""
        scale = 1.0 + self.k_alpha * self.B[2, 0]
        return np.append(scale * self.k_x, self.k_alpha)


def sdf_lqr_design(
    inertia: float,
    q_angle: float,
    q_rate: float,
    q_accel: float,
    q_integral: float,
    r: float,
    inertia_ratio: float = 0.0,
) -> SdfLqrDesign:
    """The well-posed state-derivative LQR of this module's docstring: the continuous Riccati
    equation with the cross term, K = R'^-1 (B' P + N'), by Newton-Kleinman iteration from the
    gain that puts the triple integrator's poles at -w, w the Butterworth radius (:func:`lqr_cross`)."""
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    B = np.array([[0.0], [0.0], [1.0 / inertia]])
    Q = np.diag([q_angle, q_rate, q_accel])
    QA = matmul(Q, A)
    Qp = matmul(A.T, QA) + np.diag([q_integral, 0.0, 0.0])
    Rp = r + float(matmul(B.T, matmul(Q, B))[0, 0])
    N = matmul(QA.T, B)  # A^T Q B
    w = pm.power(q_integral / (Rp * inertia * inertia), 1.0 / 6.0)
    K0 = np.array([[inertia * w * w * w, 3.0 * inertia * w * w, 3.0 * inertia * w]])
    K = lqr_cross(A, B, Qp, Rp, N, K0)
    poles = np.linalg.eigvals(A - B @ K)  # reported only
    return SdfLqrDesign(np.asarray(K).ravel(), inertia_ratio * inertia, poles, A, B)


def lqr_cross(A, B, Q, r: float, N, K0, iterations: int = 100) -> np.ndarray:
    """The LQR gain of x' = A x + B u (one input), cost x'Qx + 2x'Nu + r u^2: Newton-Kleinman
    (Kleinman, IEEE TAC 13(1), 1968) from the stabilizing ``K0``, each step a Lyapunov
    equation (A - B K)' P + P (A - B K) + Q - N K - K'N' + r K'K = 0 and K = (B'P + N')/r,
    in :mod:`hil.portable_linalg` (the same bits on every machine), until K stops moving at
    1e-15 of itself (or a step would leave the stabilizing solution, as rounding can make it
    when the closed-loop poles are many decades apart: the last stabilizing K is kept)."""
    K = np.asarray(K0, dtype=float)
    for _ in range(iterations):
        Ac = A - matmul(B, K)
        NK = matmul(N, K)
        P = lyapunov(Ac, Q - NK - NK.T + r * matmul(K.T, K))
        new = (matmul(B.T, P) + N.T) / r
        if np.linalg.eigvals(A - B @ new).real.max() >= 0.0:
            break  # rounding lost the stabilizing solution (poles decades apart): keep the last
        moved = float(np.max(np.abs(new - K)))
        K = new
        if moved <= 1e-15 * float(np.max(np.abs(K))):
            break
    return K


def sdf_lqr_for(spec: RigFile, axis: str, table: str = "sdf_lqr") -> SdfLqrDesign:
    """The state-derivative LQR of ``[controllers.<table>.<axis>]`` (sdf_lqr or sdf_ff)."""
    w = getattr(getattr(spec.controllers, table), axis)
    return sdf_lqr_design(
        getattr(spec.axes, axis).inertia_kgm2,
        w.q_angle,
        w.q_rate,
        w.q_accel,
        w.q_integral,
        w.r,
        w.inertia_ratio,
    )


def sdf_law(spec: RigFile, axis: str, dt: float, table: str) -> StateDerivativeController:
    """The state-derivative law of ``[controllers.<table>.<axis>]`` at ``dt``."""
    k = sdf_lqr_for(spec, axis, table).gains
    w = getattr(getattr(spec.controllers, table), axis)
    return StateDerivativeController(
        k[0],
        k[1],
        k[2],
        k[3],
        dt,
        torque_limit(spec, axis),
        standard_law(spec, axis, dt),
        accel_notch(w.accel_notch_hz, w.accel_notch_q, dt),
    )


def sdf_blocks(spec: RigFile, axis: str, table: str):
    """[w^, a^] -> u of u = -(k_omega + k_theta I + k_int I^2) w^ - k_alpha N a^."""
    import control

    from hil.control import blocks as B

    dt = spec.loop.period_s
    k = sdf_lqr_for(spec, axis, table).gains  # [k_int, k_theta, k_omega, k_alpha]
    wcfg = getattr(getattr(spec.controllers, table), axis)
    notch = B.notch(accel_notch(wcfg.accel_notch_hz, wcfg.accel_notch_q, dt), dt)
    parts = [
        B.named(B.pii2(k[2], k[1], k[0], dt), dt, "w", "uw", "R"),
        B.named(notch, dt, "a", "af", "N"),
        B.gain([[-1.0, -k[3]]], dt, ["uw", "af"], "u", "s"),
    ]
    return control.interconnect(parts, inputs=["w", "a"], outputs="u", dt=dt)


_KNOBS = ("bandwidth_hz", "inertia_ratio", "angle_weight", "rate_weight")


def _start(table: str):
    """Start of an SDF-LQR table: its bandwidth (the radius of the Butterworth pattern,
    (q_integral / (r J^2))^(1/6)), its electronic inertia, and its angle and rate weights
    relative to the integral's at that radius (q_angle = a q_integral / w_b^2, q_rate =
    b q_integral / w_b^4)."""

    def start(spec: RigFile, axis: str) -> list[float]:
        w, J = (
            getattr(getattr(spec.controllers, table), axis),
            getattr(spec.axes, axis).inertia_kgm2,
        )
        wb = (w.q_integral / (w.r * J * J)) ** (1 / 6)
        return [
            wb / (2 * math.pi),
            max(w.inertia_ratio, 1e-3),
            max(w.q_angle * wb**2 / w.q_integral, 1e-3),
            max(w.q_rate * wb**4 / w.q_integral, 1e-3),
        ]

    return start


def _apply(table: str):
    def apply(spec: RigFile, axis: str, x: dict) -> tuple[str, dict]:
        J = getattr(spec.axes, axis).inertia_kgm2
        r = getattr(getattr(spec.controllers, table), axis).r
        wb = 2 * math.pi * x["bandwidth_hz"]
        q = wb**6 * J * J * r
        # a weight at the lower bound is the rule's zero (log space cannot hold 0)
        a = 0.0 if x.get("angle_weight", 0.0) <= 1e-3 else x["angle_weight"]
        b = 0.0 if x.get("rate_weight", 0.0) <= 1e-3 else x["rate_weight"]
        return table, {
            "q_integral": q,
            "q_angle": a * q / wb**2,
            "q_rate": b * q / wb**4,
            "inertia_ratio": x["inertia_ratio"],
        }

    return apply


def sdf_space(table: str, others: tuple[tuple[float, ...], ...], weighted: bool) -> DesignSpace:
    """An SDF-LQR's space. ``weighted``: the tuning may weight angle and rate where the margins
    need it (preferring none); otherwise it holds them at zero (the Butterworth pattern)."""
    zero = {"angle_weight": 1e-3, "rate_weight": 1e-3}  # the lower bound: no weight
    return DesignSpace(
        _KNOBS,
        ((2.0, 150.0), (0.001, 3.0), (0.001, 10.0), (0.001, 10.0)),
        _start(table),
        _apply(table),
        "bandwidth_hz",
        others,
        fixed={} if weighted else {"angle_weight": 0.0, "rate_weight": 0.0},
        prefer=zero if weighted else {},
    )


def sdf_report_gains(ctl: Any) -> dict:
    """k_theta, k_omega, k_alpha and the standard fallback's gains."""
    out = {k: float(getattr(ctl, k)) for k in ("k_theta", "k_omega", "k_alpha")}
    return out | pii2_gains(ctl.std, "standard_")


class SdfLqrKind(ControllerKindBase):
    name = "sdf-lqr"
    rank = 3
    summary = "state-derivative-feedback LQR"
    reference = "thesis 2.4.4, eqs. 2.132-2.146 (well posed: hil.control.kinds.sdf_lqr)"
    tables = (ControllerTable("sdf_lqr", SdfLqrSpec),)
    requires = ("standard", "sdf_lqr")
    space = sdf_space(
        "sdf_lqr",
        ((25.0, 0.05, 0.001, 0.001), (25.0, 0.5, 0.001, 0.001), (20.0, 0.01, 1.0, 0.001)),
        True,
    )

    def build(self, spec: RigFile, axis: str, dt: float) -> StateDerivativeController:
        return sdf_law(spec, axis, dt, "sdf_lqr")

    def blocks(self, spec: RigFile, axis: str, gains: Any = None):
        return sdf_blocks(spec, axis, "sdf_lqr")

    def report_gains(self, ctl: Any) -> dict:
        return sdf_report_gains(ctl)


KIND = SdfLqrKind()

"""The control laws of :mod:`hil.control.laws` as compiled kernels, their state in arrays.

A virtual-time run steps whole blocks of ticks in one compiled call (:mod:`hil.loop.batch`);
the controller inside that call is :func:`step`, on a parameter array ``p`` and a state array
``s`` packed from a built controller by :func:`pack`. The Python classes stay the reference:
every operation here is theirs, in their order (IEEE doubles, no fused multiply-add), so a run
through the kernels gives the bytes the Python laws give (tests/test_batched_ticks.py runs both).

Layout: ``p[0:HEADER]`` holds the law's kind and the offsets of its parts in ``p`` and ``s``
(-1: absent); each part (PII2, second-order sections, Coulomb friction feedforward, the law's
own states) is a run of values at its offset, in the order :func:`pack` writes them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from hil.control import laws as L

# law kinds
STD, LTE, ACCEL, SDF = 0, 1, 2, 3
# header slots of p
(
    H_KIND,
    H_STD_P,
    H_STD_S,
    H_NOTCH_P,
    H_NOTCH_S,
    H_FRIC_P,
    H_FRIC_S,
    H_LAW_P,
    H_LAW_S,
    H_LPF_P,
    H_LPF_S,
    H_COMP_S,
    H_MODE,
    H_TORQUE,
) = range(14)
HEADER = 14


@dataclass
class CompiledLaw:
    """One axis's controller as arrays for :func:`step`, and how to read it back."""

    p: np.ndarray
    s: np.ndarray
    mode_at: int  # where in ``s`` the law's mode and its output torque are
    torque_at: int


# --- kernels --------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _std_step(p, i, s, j, rate, rate_ref, bias):
    """PII2 (eq. 2.106) with conditional integration; p[i:] kp ki kv dt lim, s[j:] i1 i2
    torque saturated mode."""
    kp, ki, kv, dt, lim = p[i], p[i + 1], p[i + 2], p[i + 3], p[i + 4]
    e = rate_ref - rate
    i1 = s[j] + e * dt
    i2 = s[j + 1] + i1 * dt
    u = kp * e + ki * i1 + kv * i2 + bias
    if u > lim or u < -lim:
        s[j + 3] = 1.0
        if (u > lim and e > 0.0) or (u < -lim and e < 0.0):
            i1, i2 = s[j], s[j + 1]
            u = kp * e + ki * i1 + kv * i2 + bias
        u = lim if u > lim else (-lim if u < -lim else u)
    else:
        s[j + 3] = 0.0
    s[j] = i1
    s[j + 1] = i2
    s[j + 2] = u
    return u


@njit(cache=True, inline="always")
def _std_track(p, i, s, j, torque, rate, rate_ref):
    """The PII2's integral set so that its next output continues from ``torque``."""
    kp, ki, kv = p[i], p[i + 1], p[i + 2]
    e = rate_ref - rate
    rest = torque - kp * e - kv * s[j + 1]
    if ki > 0.0:
        s[j] = rest / ki
    elif kv > 0.0:
        s[j + 1] = (torque - kp * e) / kv
    s[j + 2] = torque


@njit(cache=True)
def _sos_step(p, i, s, j, x):
    """Second-order sections, direct form II transposed; p[i] the count, then b0 b1 b2 a0 a1 a2
    per section; s[j:] two delays per section."""
    n = int(p[i])
    for k in range(n):
        c = i + 1 + 6 * k
        z = j + 2 * k
        y = p[c] * x + s[z]
        s[z] = p[c + 1] * x - p[c + 4] * y + s[z + 1]
        s[z + 1] = p[c + 2] * x - p[c + 5] * y
        x = y
    return x


@njit(cache=True)
def _sos_reset(p, i, s, j):
    for k in range(2 * int(p[i])):
        s[j + k] = 0.0


@njit(cache=True)
def _friction_step(p, i, s, j, angle, inertial_rate, rate_ref):
    """:class:`hil.control.laws.CoulombFrictionFeedforward`'s step. p[i:] fc inv_band lead
    inv_dt engage release decay k_gate step_w k_sign k_slope align_n align_f; s[j:] level base
    weight stage1 stage2 slope angle torque engaged primed switches, then the past rates."""
    fc, inv_band, lead, inv_dt = p[i], p[i + 1], p[i + 2], p[i + 3]
    engage, release, decay, k_gate = p[i + 4], p[i + 5], p[i + 6], p[i + 7]
    step_w, k, k_slope, n, f = p[i + 8], p[i + 9], p[i + 10], int(p[i + 11]), p[i + 12]
    if s[j + 9] == 0.0:
        s[j + 6] = angle
        s[j + 9] = 1.0
    v = (angle - s[j + 6]) * inv_dt
    s[j + 6] = angle
    past = j + 11
    for m in range(n + 1, 0, -1):
        s[past + m] = s[past + m - 1]
    s[past] = v
    base = inertial_rate - ((1.0 - f) * s[past + n] + f * s[past + n + 1])
    stage1 = s[j + 3] + (base - s[j + 3]) * k
    s[j + 3] = stage1
    prev = s[j + 4]
    smooth = prev + (stage1 - prev) * k
    s[j + 4] = smooth
    slope = s[j + 5] + ((smooth - prev) * inv_dt - s[j + 5]) * k_slope
    s[j + 5] = slope
    s[j + 1] += (base - s[j + 1]) * k_gate
    ab = s[j + 1] if s[j + 1] > 0.0 else -s[j + 1]
    level = s[j] * decay
    level = ab if ab > level else level
    s[j] = level
    if s[j + 8] != 0.0:
        if level < release:
            s[j + 8] = 0.0
            s[j + 10] += 1.0
    elif level > engage:
        s[j + 8] = 1.0
        s[j + 10] += 1.0
    w = s[j + 2] + (step_w if s[j + 8] != 0.0 else -step_w)
    w = 1.0 if w > 1.0 else (0.0 if w < 0.0 else w)
    s[j + 2] = w
    psi = smooth + slope * lead
    x = (rate_ref - psi) * inv_band
    x = 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
    t = w * fc * x
    s[j + 7] = t
    return t


@njit(cache=True, inline="always")
def _fallback(p, s, lj, rate, rate_ref, mode):
    """The standard law, entered bumplessly from the torque last written (s[lj] torque,
    s[lj + 1] mode of the acceleration-feedback law)."""
    i, j = int(p[H_STD_P]), int(p[H_STD_S])
    if s[lj + 1] == 0.0:
        _std_track(p, i, s, j, s[lj], rate, rate_ref)
    s[lj + 1] = mode
    u = _std_step(p, i, s, j, rate, rate_ref, 0.0)
    s[lj] = u
    return u


@njit(cache=True)
def _lte_step(p, s, rate, accel, valid, rate_ref, rel_angle, fric):
    """:class:`hil.control.laws.LoadTorqueController`'s step (eqs. 2.114-2.119). p[law:]
    inertia n frac; s[law:] torque mode estimate, then the past torques."""
    li, lj = int(p[H_LAW_P]), int(p[H_LAW_S])
    ff = 0.0
    driven = True
    if fric:
        fi, fj = int(p[H_FRIC_P]), int(p[H_FRIC_S])
        ff = _friction_step(p, fi, s, fj, rel_angle, rate, rate_ref)
        driven = s[fj + 8] != 0.0 or s[fj + 2] > 0.0
    inertia, n, f = p[li], int(p[li + 1]), p[li + 2]
    past = lj + 3
    if valid and driven:
        if s[lj + 1] != 0.0:
            s[lj + 1] = 0.0
            _sos_reset(p, int(p[H_LPF_P]), s, int(p[H_LPF_S]))
        delayed = (1.0 - f) * s[past + n - 1] + f * s[past + n]
        est = _sos_step(p, int(p[H_LPF_P]), s, int(p[H_LPF_S]), inertia * accel - delayed)
        s[lj + 2] = est
        u = _std_step(p, int(p[H_STD_P]), s, int(p[H_STD_S]), rate, rate_ref, ff - est)
    else:
        s[lj + 2] = 0.0
        ff = 0.0
        u = _fallback(p, s, lj, rate, rate_ref, 2.0 if valid else 1.0)
    if p[H_NOTCH_P] >= 0:
        u = _sos_step(p, int(p[H_NOTCH_P]), s, int(p[H_NOTCH_S]), u)
        lim = p[int(p[H_STD_P]) + 4]
        u = lim if u > lim else (-lim if u < -lim else u)
    s[lj] = u
    for m in range(n + 1, 0, -1):
        s[past + m] = s[past + m - 1]
    s[past] = u - ff
    return u


@njit(cache=True)
def _accel_law(p, s, rate, accel, rate_ref):
    """:class:`hil.control.laws.AccelerationLoopController`'s law (eqs. 2.120-2.122). p[law:]
    kp ki kv ka kai dt lim; s[law:] torque mode i1 i2 ia."""
    li, lj = int(p[H_LAW_P]), int(p[H_LAW_S])
    kp, ki, kv, ka, kai, dt, lim = (
        p[li], p[li + 1], p[li + 2], p[li + 3], p[li + 4], p[li + 5], p[li + 6]
    )  # fmt: skip
    e = rate_ref - rate
    i1 = s[lj + 2] + e * dt
    i2 = s[lj + 3] + i1 * dt
    a_ref = kp * e + ki * i1 + kv * i2
    ea = a_ref - accel
    if s[lj + 1] != 0.0:
        s[lj + 1] = 0.0
        s[lj + 4] = (s[lj] - ka * ea) / kai if kai > 0.0 else 0.0
    ia = s[lj + 4] + ea * dt
    u = ka * ea + kai * ia
    if u > lim or u < -lim:
        if (u > 0.0) == (ea > 0.0):
            i1, i2, ia = s[lj + 2], s[lj + 3], s[lj + 4]
            a_ref = kp * e + ki * i1 + kv * i2
            ea = a_ref - accel
            u = ka * ea + kai * ia
        u = lim if u > lim else (-lim if u < -lim else u)
    s[lj + 2] = i1
    s[lj + 3] = i2
    s[lj + 4] = ia
    s[lj] = u
    return u


@njit(cache=True)
def _sdf_law(p, s, rate, accel, rate_ref):
    """:class:`hil.control.laws.StateDerivativeController`'s law (2.4.4). p[law:] k_int
    k_theta k_omega k_alpha dt lim; s[law:] torque mode theta integral."""
    li, lj = int(p[H_LAW_P]), int(p[H_LAW_S])
    k_int, k_theta, k_omega, k_alpha, dt, lim = (
        p[li], p[li + 1], p[li + 2], p[li + 3], p[li + 4], p[li + 5]
    )  # fmt: skip
    w = rate - rate_ref
    theta = s[lj + 2] + w * dt
    if s[lj + 1] != 0.0:
        s[lj + 1] = 0.0
        s[lj + 3] = -(s[lj] + k_theta * theta + k_omega * w + k_alpha * accel) / k_int
    integral = s[lj + 3] + theta * dt
    u = -(k_int * integral + k_theta * theta + k_omega * w + k_alpha * accel)
    if u > lim or u < -lim:
        if (u > 0.0) == (-theta > 0.0):
            integral = s[lj + 3]
            u = -(k_int * integral + k_theta * theta + k_omega * w + k_alpha * accel)
        u = lim if u > lim else (-lim if u < -lim else u)
    s[lj + 2] = theta
    s[lj + 3] = integral
    s[lj] = u
    return u


@njit(cache=True)
def _acceleration_law(p, s, kind, rate, accel, valid, rate_ref):
    """:class:`hil.control.laws._AccelerationLaw`'s step: the optional notch on the
    acceleration (stepped with zero while the array is invalid), the law, or the fallback."""
    if p[H_NOTCH_P] >= 0:
        accel = _sos_step(p, int(p[H_NOTCH_P]), s, int(p[H_NOTCH_S]), accel if valid else 0.0)
    if valid:
        if kind == ACCEL:
            return _accel_law(p, s, rate, accel, rate_ref)
        return _sdf_law(p, s, rate, accel, rate_ref)
    lj = int(p[H_LAW_S])
    if kind == SDF:  # the attitude error and its integral go on under the standard law
        li = int(p[H_LAW_P])
        dt = p[li + 4]
        theta = s[lj + 2] + (rate - rate_ref) * dt
        s[lj + 2] = theta
        s[lj + 3] += theta * dt
    return _fallback(p, s, lj, rate, rate_ref, 1.0)


@njit(cache=True)
def _law_step(p, s, rate, accel, valid, rate_ref, rel_angle, fric):
    kind = int(p[H_KIND])
    if kind == STD:
        return _std_step(p, int(p[H_STD_P]), s, int(p[H_STD_S]), rate, rate_ref, 0.0)
    if kind == LTE:
        return _lte_step(p, s, rate, accel, valid, rate_ref, rel_angle, fric)
    return _acceleration_law(p, s, kind, rate, accel, valid, rate_ref)


@njit(cache=True)
def step(p, s, rate, accel, valid, rate_ref, rel_angle):
    """One tick of the packed controller: torque (N m); its mode in ``s[p[H_MODE]]``."""
    comp = int(p[H_COMP_S])
    if comp < 0:
        return _law_step(p, s, rate, accel, valid, rate_ref, rel_angle, p[H_FRIC_P] >= 0)
    # FrictionCompensated: the law unchanged plus the feedforward, limited
    ff = _friction_step(p, int(p[H_FRIC_P]), s, int(p[H_FRIC_S]), rel_angle, rate, rate_ref)
    u = _law_step(p, s, rate, accel, valid, rate_ref, 0.0, False) + ff
    lim = s[comp + 1]  # the wrapper's limit, kept beside its output
    u = lim if u > lim else (-lim if u < -lim else u)
    s[comp] = u
    return u


# --- packing --------------------------------------------------------------------------------
class _Packer:
    def __init__(self) -> None:
        self.p: list[float] = [-1.0] * HEADER
        self.s: list[float] = []

    def part(self, slot_p: int, slot_s: int, pvals, svals) -> None:
        self.p[slot_p] = float(len(self.p))
        self.p.extend(float(v) for v in pvals)
        if slot_s >= 0:
            self.p[slot_s] = float(len(self.s))
        self.s.extend(float(v) for v in svals)

    def std(self, c: L.StandardController) -> None:
        self.part(
            H_STD_P,
            H_STD_S,
            (c.kp, c.ki, c.kv, c.dt, c.limit),
            (c.i1, c.i2, c.torque, c.saturated, c.mode),
        )

    def sos(self, slot_p: int, slot_s: int, f: L.SOSFilter) -> None:
        coeffs = [len(f.sections)] + [v for sec in f.sections for v in sec]
        self.part(slot_p, slot_s, coeffs, f.values())

    def friction(self, f: L.CoulombFrictionFeedforward) -> None:
        self.part(
            H_FRIC_P,
            H_FRIC_S,
            (
                f.fc, f.inv_band, f.lead, f.inv_dt, f.engage, f.release, f.decay, f.k_gate,
                f.step_w, f.k_sign, f.k_slope, f.align_n, f.align_f,
            ),
            (
                f.level, f.base, f.weight, f.stage1, f.stage2, f.slope, f.angle, f.torque,
                f.engaged, f.primed, f.switches, *f.past_v,
            ),
        )  # fmt: skip


def pack(ctl) -> CompiledLaw | None:
    """The compiled form of a controller built from :mod:`hil.control.laws` (its current
    state), or None for a law this module does not know (it then runs tick by tick)."""
    k = _Packer()
    comp = None
    if type(ctl) is L.FrictionCompensated:
        comp, ctl = ctl, ctl.law
        if type(ctl) not in (L.AccelerationLoopController, L.StateDerivativeController):
            return None
    t = type(ctl)
    if t is L.StandardController:
        k.p[H_KIND] = STD
        k.std(ctl)
        mode_at = torque_at = int(k.p[H_STD_S])
        mode_at += 4
        torque_at += 2
    elif t in (L.LoadTorqueController, L.AccelerationLoopController, L.StateDerivativeController):
        k.std(ctl.std)
        if ctl.notch is not None:
            k.sos(H_NOTCH_P, H_NOTCH_S, ctl.notch)
        if t is L.LoadTorqueController:
            k.p[H_KIND] = LTE
            if ctl.friction is not None:
                k.friction(ctl.friction)
            k.sos(H_LPF_P, H_LPF_S, ctl.lpf)
            k.part(
                H_LAW_P,
                H_LAW_S,
                (ctl.inertia, ctl._n, ctl._frac),
                (ctl.torque, ctl.mode, ctl.estimate, *ctl._past),
            )
        elif t is L.AccelerationLoopController:
            k.p[H_KIND] = ACCEL
            k.part(
                H_LAW_P,
                H_LAW_S,
                (ctl.kp, ctl.ki, ctl.kv, ctl.ka, ctl.kai, ctl.dt, ctl.limit),
                (ctl.torque, ctl.mode, ctl.i1, ctl.i2, ctl.ia),
            )
        else:
            k.p[H_KIND] = SDF
            k.part(
                H_LAW_P,
                H_LAW_S,
                (ctl.k_int, ctl.k_theta, ctl.k_omega, ctl.k_alpha, ctl.dt, ctl.limit),
                (ctl.torque, ctl.mode, ctl.theta, ctl.integral),
            )
        mode_at = int(k.p[H_LAW_S]) + 1
        torque_at = int(k.p[H_LAW_S])
    else:
        return None
    if comp is not None:
        k.friction(comp.friction)
        k.p[H_COMP_S] = float(len(k.s))
        k.s.extend((comp.torque, comp.limit))  # the output and its limit
        torque_at = int(k.p[H_COMP_S])
    k.p[H_MODE] = mode_at
    k.p[H_TORQUE] = torque_at
    return CompiledLaw(np.array(k.p), np.array(k.s), mode_at, torque_at)


class CompiledController:
    """A packed controller behind the :class:`hil.control.kind.Controller` protocol: the tick
    path and the batches step the same arrays."""

    def __init__(self, law: CompiledLaw, reference) -> None:
        self.law = law
        self.p, self.s = law.p, law.s
        self.limit = getattr(reference, "limit", None)
        self._mode_at, self._torque_at = law.mode_at, law.torque_at
        self._initial = law.s.copy()

    @property
    def mode(self) -> int:
        return int(self.s[self._mode_at])

    @property
    def torque(self) -> float:
        return float(self.s[self._torque_at])

    def step(self, rate, accel, accel_valid=True, rate_ref=0.0, rel_angle=0.0) -> float:
        return step(self.p, self.s, rate, accel, accel_valid, rate_ref, rel_angle)

    def reset(self) -> None:
        self.s[:] = self._initial

    def state(self) -> tuple[float, ...]:
        return tuple(self.s.tolist())

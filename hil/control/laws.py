"""Control laws (pure, per axis): fused estimates in, torque out (thesis 2.4, 3.4).

Every controller satisfies :class:`hil.control.kind.Controller`:
``step(rate, accel, accel_valid, rate_ref, rel_angle=...) -> torque`` on the
fused inertial rate (rad/s) and acceleration (rad/s^2) and the bearing's encoder angle (rad, used
only by friction compensation), with the torque limit (N m) and anti-windup by conditional
integration: while the output is saturated, integrators do not integrate in the direction that
drives it further into the limit; ``reset()`` returns it to the state it was built in and
``state()`` gives its internal states. ``mode`` is 0 when the controller runs its own law, 1 when an
acceleration-feedback controller has fallen back to the standard law because the array's
acceleration is invalid (saturated channel, 5.2), and 2 when ``dob-ff`` runs the standard law
because the base does not drive the bearing; every switch is bumpless (the controller taking
over is initialised to the torque last written).

- :class:`StandardController`: PII2 on the rate error (eq. 2.106).
- :class:`LoadTorqueController`: standard + load torque estimator D = J alpha - Tm through a
  low-pass filter, fed forward (2.4.2, eqs. 2.114-2.119).
- :class:`AccelerationLoopController`: PII2 outer loop giving an acceleration reference, PI
  inner loop on the measured acceleration (2.4.3, eqs. 2.120-2.122).
- :class:`StateDerivativeController`: u = -(K_theta theta + K_omega omega + K_alpha alpha), the
  state-derivative-feedback LQR of 2.4.4 (gains from :mod:`hil.control.design`).
- ``dob``, beyond the thesis: :class:`LoadTorqueController` with a low-order binomial Q filter
  instead of the 7th-order Butterworth and a notch on the torque command at the structural
  resonance (Ohnishi's disturbance observer with Umeno and Hori's binomial Q filters).
- ``dob-ff``, beyond the thesis: ``dob`` plus :class:`CoulombFrictionFeedforward`, the bearing's
  Coulomb friction fed forward from the encoder, the observer left with the model's error.
- ``sdf-ff``, beyond the thesis: :class:`FrictionCompensated` state-derivative LQR (its own
  weights, tuned at PM >= 30 deg / GM >= 6 dB) plus the same friction feedforward.
"""

from __future__ import annotations

import math

from hil import portable_math as pm


def delay_taps(ticks: float, at_least: int = 1) -> tuple[int, float]:
    """A delay of ``ticks`` as (n, f): (1 - f) x_{k-n} + f x_{k-n-1}, n >= ``at_least`` (a
    command delay is at least one tick: this tick's acts on the plant at the next)."""
    return max(at_least, int(ticks)), (ticks - int(ticks) if ticks >= at_least else 0.0)


class StandardController:
    """PII2: u = Kp e + Ki int e + Kv int int e + bias, e = rate_ref - rate (eq. 2.106)."""

    __slots__ = ("kp", "ki", "kv", "dt", "limit", "i1", "i2", "torque", "saturated", "mode")

    def __init__(self, kp: float, ki: float, kv: float, dt: float, torque_limit: float) -> None:
        self.kp, self.ki, self.kv, self.dt, self.limit = kp, ki, kv, dt, torque_limit
        self.i1 = 0.0  # integral of the rate error, rad
        self.i2 = 0.0  # double integral of the rate error, rad s
        self.torque = 0.0
        self.saturated = False
        self.mode = 0

    @classmethod
    def from_gains(cls, gains, dt: float, torque_limit: float) -> StandardController:
        return cls(gains.kp, gains.ki, gains.kv, dt, torque_limit)

    def step(
        self,
        rate: float,
        accel: float = 0.0,
        accel_valid: bool = True,
        rate_ref: float = 0.0,
        rel_angle: float = 0.0,
        *,
        bias: float = 0.0,
    ) -> float:
        e = rate_ref - rate
        dt = self.dt
        i1 = self.i1 + e * dt
        i2 = self.i2 + i1 * dt
        u = self.kp * e + self.ki * i1 + self.kv * i2 + bias
        lim = self.limit
        if u > lim or u < -lim:
            self.saturated = True
            if (u > lim and e > 0.0) or (u < -lim and e < 0.0):
                i1, i2 = self.i1, self.i2
                u = self.kp * e + self.ki * i1 + self.kv * i2 + bias
            u = lim if u > lim else (-lim if u < -lim else u)
        else:
            self.saturated = False
        self.i1, self.i2 = i1, i2
        self.torque = u
        return u

    def reset(self) -> None:
        self.i1 = self.i2 = self.torque = 0.0
        self.saturated = False
        self.mode = 0

    def state(self) -> tuple[float, ...]:
        return (self.i1, self.i2, self.torque)

    def track(self, torque: float, rate: float, rate_ref: float = 0.0) -> None:
        """Set the integral so that the next output continues from ``torque`` (bumpless)."""
        e = rate_ref - rate
        rest = torque - self.kp * e - self.kv * self.i2
        if self.ki > 0.0:
            self.i1 = rest / self.ki
        elif self.kv > 0.0:
            self.i2 = (torque - self.kp * e) / self.kv
        self.torque = torque


class SOSFilter:
    """A cascade of second-order sections (scipy's ``sos`` layout), direct form II transposed."""

    __slots__ = ("sections", "state")

    def __init__(self, sos) -> None:
        self.sections = [tuple(float(v) for v in row) for row in sos]
        self.state = [[0.0, 0.0] for _ in self.sections]

    def step(self, x: float) -> float:
        for (b0, b1, b2, _a0, a1, a2), z in zip(self.sections, self.state):
            y = b0 * x + z[0]
            z[0] = b1 * x - a1 * y + z[1]
            z[1] = b2 * x - a2 * y
            x = y
        return x

    def reset(self) -> None:
        for z in self.state:
            z[0] = z[1] = 0.0

    def values(self) -> tuple[float, ...]:
        """The sections' delay states, in order."""
        return tuple(v for z in self.state for v in z)


class CoulombFrictionFeedforward:
    """T_ff = w F_c sat(v^ / v_b): the bearing's Coulomb friction (3.1.3, part of eq. 2.92's D)
    predicted and fed forward (model-based friction compensation, Armstrong-Helouvry, Dupont and
    Canudas de Wit, Automatica 30(7), 1994, section 5.2).

    The friction opposes the bearing's relative rate: the commanded inertial rate less the base's
    rate about the axis (eq. 2.92: eta' = omega - psi'). The base's rate psi' is estimated as the
    fused inertial rate less the encoder's rate delayed by ``align_s`` (the gyro path's delay,
    so the two agree on any motion the payload shares with the bearing), low-passed by two
    first-order stages at ``sign_hz`` and extrapolated over ``lead_s`` with a slope filtered at
    sign_hz / 4: v^ = omega_ref - psi'^, softened to a linear band |v^| < v_b. The sign is not
    read from the bearing's own encoder rate because at a slow reversal the bearing creeps and
    that rate dithers around zero, and a relay on it drives a stick-slip limit cycle (measured:
    30-40 urad at 16-23 Hz around each reversal of a 0.05 Hz yaw). The filtering keeps the
    azimuth's phase crossover (~119 Hz) out of the sign: a faster sign path with a lead closed
    a limit cycle there.

    ``driven`` says whether the base drives the bearing at all. A bearing the base does not turn
    (the axis a test does not move) sticks, and compensating its friction removes the only
    damping it has at rest: it hunts. The base's rate, low-passed at ``gate_hz``, is held at its
    peak (decaying with ``hold_s``); the gate engages above ``engage_radps`` and releases below
    ``release_radps`` (hysteresis: a motion near one threshold does not chatter), and the weight
    w ramps between 0 and 1 over ``ramp_s`` (no torque step at a switch). Pure: encoder angle,
    inertial rate and its reference in, torque out.
    """

    __slots__ = (
        "fc",
        "inv_band",
        "lead",
        "inv_dt",
        "engage",
        "release",
        "decay",
        "k_gate",
        "step_w",
        "level",
        "base",
        "k_sign",
        "stage1",
        "stage2",
        "slope",
        "k_slope",
        "past_v",
        "align_n",
        "align_f",
        "weight",
        "engaged",
        "switches",
        "angle",
        "torque",
        "primed",
    )

    def __init__(
        self,
        coulomb_nm: float,
        band_radps: float,
        lead_s: float,
        engage_radps: float,
        hold_s: float,
        dt: float,
        release_radps: float | None = None,
        gate_hz: float = 5.0,
        ramp_s: float = 0.05,
        sign_hz: float = 50.0,
        align_s: float = 0.0,
    ) -> None:
        self.fc, self.inv_band, self.lead = coulomb_nm, 1.0 / band_radps, lead_s
        self.inv_dt = 1.0 / dt
        self.engage = engage_radps
        self.release = 0.5 * engage_radps if release_radps is None else release_radps
        self.decay = 1.0 - dt / hold_s
        self.k_gate = 1.0 - pm.exp(-2.0 * math.pi * gate_hz * dt)
        self.step_w = dt / ramp_s if ramp_s > 0 else 1.0
        self.k_sign = 1.0 - pm.exp(-2.0 * math.pi * sign_hz * dt)
        self.align_n, self.align_f = delay_taps(align_s / dt, at_least=0)
        self.past_v = [0.0] * (self.align_n + 2)  # past_v[k]: the encoder rate k ticks ago
        self.k_slope = 1.0 - pm.exp(-2.0 * math.pi * 0.25 * sign_hz * dt)
        self.level = self.base = self.weight = self.stage1 = self.stage2 = self.slope = 0.0
        self.angle = self.torque = 0.0
        self.engaged = False
        self.switches = 0
        self.primed = False

    @property
    def driven(self) -> bool:
        """The gate is engaged or the weight has not yet ramped to zero."""
        return self.engaged or self.weight > 0.0

    def reset(self) -> None:
        self.past_v = [0.0] * (self.align_n + 2)
        self.level = self.base = self.weight = self.stage1 = self.stage2 = self.slope = 0.0
        self.angle = self.torque = 0.0
        self.engaged = False
        self.switches = 0
        self.primed = False

    def state(self) -> tuple[float, ...]:
        return (
            self.level, self.base, self.weight, self.stage1, self.stage2, self.slope,
            self.angle, self.torque, float(self.engaged), float(self.primed), *self.past_v,
        )  # fmt: skip

    def step(self, angle: float, inertial_rate: float = 0.0, rate_ref: float = 0.0) -> float:
        if not self.primed:
            self.angle, self.primed = angle, True
        v = (angle - self.angle) * self.inv_dt
        self.angle = angle
        past = self.past_v
        past.pop()
        past.insert(0, v)
        # the base's rate about the axis; the encoder's rate delayed as the gyro path is, so
        # that a motion of the bearing the payload shares cancels at every frequency
        n, f = self.align_n, self.align_f
        base = inertial_rate - ((1.0 - f) * past[n] + f * past[n + 1])
        # two first-order stages at sign_hz (a 119 Hz cycle at the azimuth's phase crossover must
        # not reach the sign), and the slope for the lead through a slower one, at sign_hz / 4
        k = self.k_sign
        self.stage1 = stage1 = self.stage1 + (base - self.stage1) * k
        prev = self.stage2
        self.stage2 = smooth = prev + (stage1 - prev) * k
        self.slope = slope = (
            self.slope + ((smooth - prev) * self.inv_dt - self.slope) * self.k_slope
        )
        self.base += (base - self.base) * self.k_gate
        ab = self.base if self.base > 0.0 else -self.base
        level = self.level * self.decay
        level = ab if ab > level else level
        self.level = level
        if self.engaged:
            if level < self.release:
                self.engaged = False
                self.switches += 1
        elif level > self.engage:
            self.engaged = True
            self.switches += 1
        w = self.weight + (self.step_w if self.engaged else -self.step_w)
        self.weight = w = 1.0 if w > 1.0 else (0.0 if w < 0.0 else w)
        psi = smooth + slope * self.lead
        x = (rate_ref - psi) * self.inv_band
        x = 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
        self.torque = w * self.fc * x
        return self.torque


class FrictionCompensated:
    """Any law plus :class:`CoulombFrictionFeedforward`: u = u_law + T_ff, limited (``sdf-ff``).

    The law runs unchanged (its modes, fallback and anti-windup are its own) and the gate only
    fades the feedforward in and out, so there is no switch of law to chatter or bump.
    """

    __slots__ = ("law", "friction", "limit", "torque")

    def __init__(self, law, friction: CoulombFrictionFeedforward) -> None:
        self.law, self.friction = law, friction
        self.limit = law.limit
        self.torque = 0.0

    @property
    def mode(self) -> int:
        return self.law.mode

    def reset(self) -> None:
        self.law.reset()
        self.friction.reset()
        self.torque = 0.0

    def state(self) -> tuple[float, ...]:
        return (self.torque, *self.law.state(), *self.friction.state())

    def step(
        self,
        rate: float,
        accel: float,
        accel_valid: bool = True,
        rate_ref: float = 0.0,
        rel_angle: float = 0.0,
    ) -> float:
        ff = self.friction.step(rel_angle, rate, rate_ref)
        u = self.law.step(rate, accel, accel_valid, rate_ref) + ff
        lim = self.limit
        u = lim if u > lim else (-lim if u < -lim else u)
        self.torque = u
        return u


class _AccelerationFeedback:
    """What the acceleration-feedback controllers share: the torque limit, the standard
    controller they fall back to while the array is invalid, and an optional acceleration notch.
    """

    __slots__ = ("dt", "limit", "torque", "mode", "std", "notch")

    def __init__(
        self, dt: float, torque_limit: float, std: StandardController, notch_sos=None
    ) -> None:
        self.dt, self.limit = dt, torque_limit
        self.torque = 0.0
        self.mode = 0
        self.std = std
        self.notch = SOSFilter(notch_sos) if notch_sos is not None else None

    def reset(self) -> None:
        self.torque = 0.0
        self.mode = 0
        self.std.reset()
        if self.notch is not None:
            self.notch.reset()
        self._reset_law()

    def state(self) -> tuple[float, ...]:
        notch = self.notch.values() if self.notch is not None else ()
        return (self.torque, *self._law_state(), *self.std.state(), *notch)

    def _reset_law(self) -> None:
        """The law's own states back to zero."""

    def _law_state(self) -> tuple[float, ...]:
        return ()

    def _fallback(self, rate: float, rate_ref: float, mode: int = 1) -> float:
        """The standard law, entered bumplessly from the torque last written (mode 1: the array
        is invalid; mode 2: the bearing is not driven, ``dob-ff``)."""
        if not self.mode:
            self.std.track(self.torque, rate, rate_ref)
        self.mode = mode
        u = self.std.step(rate, rate_ref=rate_ref)
        self.torque = u
        return u


class _AccelerationLaw(_AccelerationFeedback):
    """A law on the measured acceleration (through the optional resonance notch, stepped even
    while the array is invalid, with zero input, so its state is continuous when it returns);
    the standard controller while the array is invalid."""

    __slots__ = ()

    def step(
        self,
        rate: float,
        accel: float,
        accel_valid: bool = True,
        rate_ref: float = 0.0,
        rel_angle: float = 0.0,
    ) -> float:
        notch = self.notch
        if notch is not None:
            accel = notch.step(accel if accel_valid else 0.0)
        if accel_valid:
            return self._law(rate, accel, rate_ref)
        self._hold(rate, rate_ref)
        return self._fallback(rate, rate_ref)

    def _law(self, rate: float, accel: float, rate_ref: float) -> float:
        raise NotImplementedError

    def _hold(self, rate: float, rate_ref: float) -> None:
        """The law's own states while the standard controller has the axis (default: none)."""


class LoadTorqueController(_AccelerationFeedback):
    """Standard + load torque estimator (2.4.2): D^ = LPF(J_n alpha - G'_md T_m), u = u_std - D^.

    J alpha = T_m + D on the axis (eq. 2.92 with D the disturbance, friction included). G'_md,
    the modelled drive and measurement path (2.117), is the delay of the acceleration
    measurement: the torque is taken ``delay_ticks`` ago (fractional delays interpolated), so
    that the estimate compares the acceleration with the torque that caused it; without it the
    estimator's own loop is unstable at the thesis's 60 Hz bandwidth. With the array invalid
    the estimate is dropped and absorbed into the PII2's integral (bumpless); the filter
    restarts from zero when the array is valid again.

    With a :class:`CoulombFrictionFeedforward` (``dob-ff``) the command is u_std - D^ + T_ff and
    the estimator compares the acceleration with the torque less T_ff, so that D^ estimates only
    what the friction model misses: the disturbance left on the axis is (1 - Q)(D + T_ff), the
    model's error high-passed, instead of (1 - Q) D.
    """

    __slots__ = ("inertia", "lpf", "estimate", "friction", "_past", "_n", "_frac")

    def __init__(
        self,
        std: StandardController,
        inertia: float,
        sos,
        delay_ticks: float = 1.0,
        output_notch_sos=None,
        friction: CoulombFrictionFeedforward | None = None,
    ) -> None:
        # the notch here acts on the torque command, at a structural resonance (dob)
        super().__init__(std.dt, std.limit, std, output_notch_sos)
        self.inertia = inertia
        self.lpf = SOSFilter(sos)
        self.estimate = 0.0
        self.friction = friction
        self._n, self._frac = delay_taps(delay_ticks)
        self._past = [0.0] * (self._n + 2)  # _past[0] = last torque, _past[k] = k+1 ticks ago

    def _reset_law(self) -> None:
        self.lpf.reset()
        self.estimate = 0.0
        self._past = [0.0] * (self._n + 2)
        if self.friction is not None:
            self.friction.reset()

    def _law_state(self) -> tuple[float, ...]:
        friction = self.friction.state() if self.friction is not None else ()
        return (self.estimate, *self.lpf.values(), *self._past, *friction)

    def _delayed_torque(self) -> float:
        p, n, f = self._past, self._n, self._frac
        return (1.0 - f) * p[n - 1] + f * p[n]

    def step(
        self,
        rate: float,
        accel: float,
        accel_valid: bool = True,
        rate_ref: float = 0.0,
        rel_angle: float = 0.0,
    ) -> float:
        fr = self.friction
        ff = 0.0 if fr is None else fr.step(rel_angle, rate, rate_ref)
        driven = fr is None or fr.driven
        if accel_valid and driven:
            if self.mode:
                self.mode = 0
                self.lpf.reset()
            self.estimate = self.lpf.step(self.inertia * accel - self._delayed_torque())
            u = self.std.step(rate, rate_ref=rate_ref, bias=ff - self.estimate)
        else:
            self.estimate = 0.0
            ff = 0.0
            u = self._fallback(rate, rate_ref, 2 if accel_valid else 1)
        if self.notch is not None:
            u = self.notch.step(u)
            lim = self.limit
            u = lim if u > lim else (-lim if u < -lim else u)
        self.torque = u
        past = self._past
        past.insert(0, u - ff)
        past.pop()
        return u


class AccelerationLoopController(_AccelerationLaw):
    """PII2 outer loop -> acceleration reference; PI inner loop on the measured acceleration.

    alpha_ref = kp e + ki int e + kv int int e (rad/s^2), u = Ka (alpha_ref - alpha) +
    Kai int (alpha_ref - alpha) (eqs. 2.120-2.122: Ka is the "electronic inertia" added to J).
    Falls back to the standard controller while the array is invalid.
    """

    __slots__ = ("kp", "ki", "kv", "ka", "kai", "i1", "i2", "ia")

    def __init__(
        self, kp, ki, kv, ka, kai, dt, torque_limit, std: StandardController, notch_sos=None
    ) -> None:
        super().__init__(dt, torque_limit, std, notch_sos)
        self.kp, self.ki, self.kv, self.ka, self.kai = kp, ki, kv, ka, kai
        self.i1 = self.i2 = self.ia = 0.0

    def _reset_law(self) -> None:
        self.i1 = self.i2 = self.ia = 0.0

    def _law_state(self) -> tuple[float, ...]:
        return (self.i1, self.i2, self.ia)

    def _law(self, rate: float, accel: float, rate_ref: float) -> float:
        e = rate_ref - rate
        dt = self.dt
        i1 = self.i1 + e * dt
        i2 = self.i2 + i1 * dt
        a_ref = self.kp * e + self.ki * i1 + self.kv * i2
        ea = a_ref - accel
        if self.mode:  # back from the fallback: continue from the torque last written
            self.mode = 0
            self.ia = (self.torque - self.ka * ea) / self.kai if self.kai > 0.0 else 0.0
        ia = self.ia + ea * dt
        u = self.ka * ea + self.kai * ia
        lim = self.limit
        if u > lim or u < -lim:
            if (u > 0.0) == (ea > 0.0):
                i1, i2, ia = self.i1, self.i2, self.ia
                a_ref = self.kp * e + self.ki * i1 + self.kv * i2
                ea = a_ref - accel
                u = self.ka * ea + self.kai * ia
            u = lim if u > lim else (-lim if u < -lim else u)
        self.i1, self.i2, self.ia = i1, i2, ia
        self.torque = u
        return u


class StateDerivativeController(_AccelerationLaw):
    """u = -(k_int int theta + k_theta theta + k_omega omega + k_alpha alpha), theta =
    int (omega - omega_ref): the state-derivative LQR of 2.4.4 in its well-posed form
    (:mod:`hil.control.design`); k_alpha is the electronic inertia.

    Falls back to the standard controller while the array is invalid; on return, the
    integral state is set so that the torque continues (bumpless).
    """

    __slots__ = ("k_int", "k_theta", "k_omega", "k_alpha", "theta", "integral")

    def __init__(
        self,
        k_int,
        k_theta,
        k_omega,
        k_alpha,
        dt,
        torque_limit,
        std: StandardController,
        notch_sos=None,
    ):
        super().__init__(dt, torque_limit, std, notch_sos)
        self.k_int, self.k_theta, self.k_omega, self.k_alpha = k_int, k_theta, k_omega, k_alpha
        self.theta = 0.0
        self.integral = 0.0

    def _reset_law(self) -> None:
        self.theta = self.integral = 0.0

    def _law_state(self) -> tuple[float, ...]:
        return (self.theta, self.integral)

    def _hold(self, rate: float, rate_ref: float) -> None:
        # the attitude error and its integral go on while the standard law has the axis
        theta = self.theta + (rate - rate_ref) * self.dt
        self.theta = theta
        self.integral += theta * self.dt

    def _law(self, rate: float, accel: float, rate_ref: float) -> float:
        w = rate - rate_ref
        dt = self.dt
        theta = self.theta + w * dt
        if self.mode:  # back from the fallback: continue from the torque last written
            self.mode = 0
            self.integral = (
                -(self.torque + self.k_theta * theta + self.k_omega * w + self.k_alpha * accel)
                / self.k_int
            )
        integral = self.integral + theta * dt
        u = -(
            self.k_int * integral + self.k_theta * theta + self.k_omega * w + self.k_alpha * accel
        )
        lim = self.limit
        if u > lim or u < -lim:
            if (u > 0.0) == (-theta > 0.0):
                integral = self.integral  # do not wind the integral further into the limit
                u = -(
                    self.k_int * integral
                    + self.k_theta * theta
                    + self.k_omega * w
                    + self.k_alpha * accel
                )
            u = lim if u > lim else (-lim if u < -lim else u)
        self.theta, self.integral = theta, integral
        self.torque = u
        return u

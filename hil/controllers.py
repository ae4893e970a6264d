"""Control laws (pure, per axis): state in, torque out.

:class:`PII2RateController` is the thesis's standard controller (eq. 2.106),
u = Kp e + Ki \u222be + Kv \u222b\u222be on the inertial rate error e = w_ref - w (w_ref = 0 for
stabilization), with the torque limit and conditional-integration anti-windup: while the
output is saturated, the integrators do not integrate in the direction that drives it further
into the limit.
"""

from __future__ import annotations


class PII2RateController:
    __slots__ = ("kp", "ki", "kv", "dt", "limit", "i1", "i2", "torque", "saturated")

    def __init__(self, kp: float, ki: float, kv: float, dt: float, torque_limit: float) -> None:
        self.kp = kp
        self.ki = ki
        self.kv = kv
        self.dt = dt
        self.limit = torque_limit
        self.i1 = 0.0  # integral of the rate error, rad
        self.i2 = 0.0  # double integral of the rate error, rad s
        self.torque = 0.0
        self.saturated = False

    @classmethod
    def from_gains(cls, gains, dt: float, torque_limit: float) -> PII2RateController:
        return cls(gains.kp, gains.ki, gains.kv, dt, torque_limit)

    def step(self, rate: float, rate_ref: float = 0.0) -> float:
        """Torque (N m) for the measured inertial rate (rad/s); eq. 2.106 in discrete time."""
        e = rate_ref - rate
        dt = self.dt
        i1 = self.i1 + e * dt
        i2 = self.i2 + i1 * dt
        u = self.kp * e + self.ki * i1 + self.kv * i2
        lim = self.limit
        if u > lim or u < -lim:
            self.saturated = True
            # anti-windup: keep the integrators where they were if the new error pushes outward
            if (u > lim and e > 0.0) or (u < -lim and e < 0.0):
                i1, i2 = self.i1, self.i2
                u = self.kp * e + self.ki * i1 + self.kv * i2
            u = lim if u > lim else (-lim if u < -lim else u)
        else:
            self.saturated = False
        self.i1 = i1
        self.i2 = i2
        self.torque = u
        return u

    def reset(self) -> None:
        self.i1 = self.i2 = self.torque = 0.0
        self.saturated = False

"""Physics of the first software plant: two uncoupled rigid axes on a moving base (pure).

Each axis is eq. 2.92 / 2.98: J (q'' + c') = Tm + Tfr, with q the gimbal-to-base (relative)
angle, c the carrier's inertial rate about the axis and Tfr Coulomb friction with stiction on
the relative rate q'. The motor torque is held over a tick (zero-order hold); the plant
integrates at ``substeps`` per tick, exactly for the gimbal (constant acceleration between
friction events) and with the trapezoid rule for the carrier's angle. Sticking is detected at
the relative-rate zero crossing inside a substep, break-away when the torque needed to hold the
stuck joint exceeds the stiction torque.
"""

from __future__ import annotations

from hil.kinematics import azimuth_carrier, base_rates, elevation_body_motion, elevation_carrier


class FrictionAxis:
    """One rigid axis with Coulomb friction and stiction on its relative rate (3.1.3, 3.3.3)."""

    __slots__ = ("inertia", "coulomb", "stiction", "q", "v", "acc_rel", "stuck", "friction",
                 "angle", "rate")

    def __init__(self, inertia: float, coulomb: float, stiction: float) -> None:
        self.inertia = inertia
        self.coulomb = coulomb
        self.stiction = stiction
        self.q = 0.0  # relative angle, rad
        self.v = 0.0  # relative rate, rad/s
        self.acc_rel = 0.0  # relative acceleration over the last substep, rad/s^2
        self.stuck = True
        self.friction = 0.0  # friction torque over the last substep, N m
        self.angle = 0.0  # inertial angle about the axis since start, rad (ground truth)
        self.rate = 0.0  # inertial rate about the axis, rad/s (ground truth)

    def step(self, h: float, torque: float, c0: float, c1: float, cdot: float) -> None:
        """Advance by h with motor torque ``torque``; carrier rate c0 -> c1, mean accel ``cdot``."""
        J = self.inertia
        v0 = self.v
        dc = c1 - c0
        if self.stuck:
            hold = J * cdot - torque  # friction torque that keeps q' = 0
            if abs(hold) <= self.stiction:
                self.friction = hold
                self.acc_rel = 0.0
                self._carrier_angle(h, c0, c1, 0.0)
                self.rate = c1
                return
            self.stuck = False
            direction = 1.0 if torque - J * cdot > 0.0 else -1.0
        else:
            direction = 1.0 if v0 > 0.0 else -1.0
        tf = -self.coulomb * direction
        a = (torque + tf) / J
        v1 = v0 + a * h - dc
        if v1 * direction <= 0.0:
            # relative rate reaches zero inside the step: stick there (linear crossing time)
            s = v0 / (v0 - v1) if v0 != v1 else 0.0
            self.q += 0.5 * v0 * s * h
            self.v = 0.0
            self.stuck = True
            self.friction = tf
            self.acc_rel = (0.0 - v0) / h
            self._carrier_angle(h, c0, c1, 0.5 * v0 * s * h)
            self.rate = c1
            return
        dq = 0.5 * (v0 + v1) * h
        self.q += dq
        self.v = v1
        self.friction = tf
        self.acc_rel = (v1 - v0) / h
        self._carrier_angle(h, c0, c1, dq)
        self.rate = c1 + v1

    def _carrier_angle(self, h: float, c0: float, c1: float, dq: float) -> None:
        self.angle += 0.5 * (c0 + c1) * h + dq


class GimbalPlant:
    """Base motion plus the azimuth and elevation axes, with a history for delayed sensors.

    ``advance(tick_period, tm_az, tm_el)`` integrates one tick. ``history_at(k_back)`` returns the
    relative axis state ``k_back`` substeps ago, from which :meth:`body_motion` computes what the
    inertial sensors see.
    """

    HIST_FIELDS = 7  # t, eta, eta', eta'', eps, eps', eps''

    def __init__(self, az: FrictionAxis, el: FrictionAxis, base_motion, substeps: int,
                 gravity: float, history_len: int) -> None:
        self.az = az
        self.el = el
        self.base = base_motion
        self.substeps = substeps
        self.gravity = gravity
        self.t = 0.0
        self._e9 = [0.0] * 9
        self._wb = [0.0] * 6
        self._wb_prev = [0.0] * 6
        self._wb_sensor = [0.0] * 6
        self._hist_len = max(1, history_len)
        self._hist = [0.0] * (self._hist_len * self.HIST_FIELDS)
        self._hist_head = 0
        self._eval_base(0.0, self._wb_prev)
        self._record()

    def _eval_base(self, t: float, out: list[float]) -> None:
        self.base.euler(t, self._e9)
        base_rates(self._e9, out)

    def advance(self, period: float, tm_az: float, tm_el: float) -> None:
        h = period / self.substeps
        az, el = self.az, self.el
        wb0, wb1 = self._wb_prev, self._wb
        for _ in range(self.substeps):
            t1 = self.t + h
            self._eval_base(t1, wb1)
            c0, cd0 = azimuth_carrier(wb0)
            c1, cd1 = azimuth_carrier(wb1)
            eta0, deta0 = az.q, az.v
            az.step(h, tm_az, c0, c1, 0.5 * (cd0 + cd1))
            e0, ed0 = elevation_carrier(wb0, eta0, deta0)
            e1, ed1 = elevation_carrier(wb1, az.q, az.v)
            el.step(h, tm_el, e0, e1, 0.5 * (ed0 + ed1))
            self.t = t1
            wb0, wb1 = wb1, wb0
            self._record()
        self._wb_prev, self._wb = wb0, wb1

    def _record(self) -> None:
        i = self._hist_head * self.HIST_FIELDS
        hist = self._hist
        hist[i] = self.t
        hist[i + 1] = self.az.q
        hist[i + 2] = self.az.v
        hist[i + 3] = self.az.acc_rel
        hist[i + 4] = self.el.q
        hist[i + 5] = self.el.v
        hist[i + 6] = self.el.acc_rel
        self._hist_head = (self._hist_head + 1) % self._hist_len

    def body_motion(self, k_back: int, out: list[float]) -> float:
        """Elevation-body [w, alpha, f_gravity] (9 values) as of ``k_back`` substeps ago.

        Returns that instant's time. Before the start the rig is at its initial state.
        """
        k = min(k_back, self._hist_len - 1)
        i = ((self._hist_head - 1 - k) % self._hist_len) * self.HIST_FIELDS
        hist = self._hist
        t = hist[i]
        if t < 0.0:
            t = 0.0
        e9 = self._e9
        wb = self._wb_sensor
        self.base.euler(t, e9)
        base_rates(e9, wb)
        elevation_body_motion(e9, wb, hist[i + 1], hist[i + 2], hist[i + 3], hist[i + 4],
                              hist[i + 5], hist[i + 6], self.gravity, out)
        return t

    def prefill_history(self) -> None:
        """Fill the whole history with the initial state (sensors read the rest state at start)."""
        for _ in range(self._hist_len - 1):
            self._record()


def make_plant(axes_spec, base_motion, substeps: int, gravity: float, history_len: int,
               initial_rad: tuple[float, float] = (0.0, 0.0)) -> GimbalPlant:
    """A :class:`GimbalPlant` from the rig file's [axes] table, at the given relative angles."""
    az = FrictionAxis(axes_spec.az.inertia_kgm2, axes_spec.az.coulomb_friction_nm,
                      axes_spec.az.stiction_nm)
    el = FrictionAxis(axes_spec.el.inertia_kgm2, axes_spec.el.coulomb_friction_nm,
                      axes_spec.el.stiction_nm)
    az.q, el.q = initial_rad
    plant = GimbalPlant(az, el, base_motion, substeps, gravity, history_len)
    plant.prefill_history()
    return plant


"""Physics of the first software plant: rigid inertia with Coulomb friction and stiction."""

import math

import pytest

from hil.plant import FrictionAxis, GimbalPlant


class StillBase:
    def euler(self, t, out):
        for i in range(9):
            out[i] = 0.0


class YawBase:
    """yaw = A sin(w t)."""

    def __init__(self, amp, omega):
        self.amp, self.omega = amp, omega

    def euler(self, t, out):
        for i in range(9):
            out[i] = 0.0
        a, w = self.amp, self.omega
        out[0] = a * math.sin(w * t)
        out[3] = a * w * math.cos(w * t)
        out[6] = -a * w * w * math.sin(w * t)


def plant(base, j=0.04, fc=0.14, fs=0.14, substeps=10):
    return GimbalPlant(FrictionAxis(j, fc, fs), FrictionAxis(0.0117, 0.011, 0.011), base,
                       substeps, 9.81, 2)


def test_torque_below_stiction_does_not_move_the_axis():
    p = plant(StillBase())
    for _ in range(1000):
        p.advance(1e-3, 0.139, 0.0)
    assert p.az.stuck and p.az.q == 0.0 and p.az.v == 0.0


def test_torque_above_stiction_accelerates_at_net_torque_over_inertia():
    p = plant(StillBase())
    for _ in range(100):  # 0.1 s
        p.advance(1e-3, 0.54, 0.0)
    # (0.54 - 0.14) / 0.04 = 10 rad/s^2 -> 1 rad/s after 0.1 s, 0.05 rad; exact for constant
    # acceleration, so only rounding error remains
    assert p.az.v == pytest.approx(1.0, rel=1e-12)
    assert p.az.q == pytest.approx(0.05, rel=1e-12)


def test_axis_sticks_at_reversal_and_stays_when_friction_can_hold():
    p = plant(StillBase())
    for _ in range(100):
        p.advance(1e-3, 0.54, 0.0)
    # coast with zero torque: decelerates at 0.14/0.04 = 3.5 rad/s^2, stops after 1/3.5 s
    for _ in range(400):
        p.advance(1e-3, 0.0, 0.0)
    assert p.az.stuck and p.az.v == 0.0
    stop = 0.05 + 1.0 ** 2 / (2 * 3.5)
    # the stop is found inside a 0.1 ms substep by a linear crossing: exact for constant decel
    assert p.az.q == pytest.approx(stop, rel=1e-9)


def test_frictionless_axis_keeps_its_inertial_rate_while_the_base_moves():
    amp, w = 0.1, 2 * math.pi
    p = plant(YawBase(amp, w), fc=0.0, fs=0.0)
    for _ in range(2250):
        p.advance(1e-3, 0.0, 0.0)
    # the axis starts at zero relative rate, i.e. with the base's initial inertial rate A w, and
    # keeps it: q = A w t - A sin(w t). Tolerance: the carrier angle uses the trapezoid rule on
    # 0.1 ms steps, error ~ h^2 |d3 yaw/dt3| t / 12 ~ 5e-9 rad over 2.25 s.
    t = 2.25
    assert p.az.rate == pytest.approx(amp * w, rel=1e-9)
    assert p.az.angle == pytest.approx(amp * w * t, abs=1e-7)
    assert p.az.q == pytest.approx(amp * w * t - amp * math.sin(w * t), abs=1e-7)


def test_stuck_axis_is_carried_by_the_base_until_friction_is_exceeded():
    # 1 Hz yaw of 0.01 rad: the torque to carry the inertia, J A w^2 = 0.04*0.01*39.5 = 0.0158 N m,
    # is below the 0.14 N m stiction, so the axis moves with the base
    p = plant(YawBase(0.01, 2 * math.pi))
    for _ in range(1000):
        p.advance(1e-3, 0.0, 0.0)
    assert p.az.stuck and p.az.q == 0.0
    assert p.az.rate == pytest.approx(0.01 * 2 * math.pi * math.cos(2 * math.pi), rel=1e-9)


def test_elevation_axis_is_carried_by_pitch_not_by_yaw():
    p = plant(YawBase(0.2, 2 * math.pi))
    for _ in range(500):
        p.advance(1e-3, 0.0, 0.0)
    assert p.el.rate == 0.0

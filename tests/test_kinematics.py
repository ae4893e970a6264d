"""Array kinematics (eqs. 2.10, 2.44-2.46) and the gimbal's kinematic chain."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.kinematics import (AccelerometerArray, base_rates, elevation_body_motion,
                            specific_force)
from hil.rigfile import thesis_placement

vec = st.lists(st.floats(-50, 50, allow_nan=False), min_size=3, max_size=3)


def channel_forces(spec, w, a, f0):
    positions = {s.name: tuple(s.position_m) for s in spec.sensors}
    out = np.zeros(12)
    for i, c in enumerate(spec.channels):
        out[i] = specific_force(w, a, f0, positions[c.sensor])["xyz".index(c.axis)]
    return out


@settings(max_examples=300, deadline=None)
@given(w=vec, alpha=vec, lin=vec, grav=vec)
def test_array_solves_angular_acceleration_for_random_rigid_motions(sim_rig, w, alpha, lin, grav):
    spec = sim_rig.spec.accelerometers
    array = AccelerometerArray.from_spec(spec)
    # specific force at the centre: linear acceleration minus gravity, any direction
    f0 = tuple(lin[i] - grav[i] for i in range(3))
    forces = channel_forces(spec, tuple(w), tuple(alpha), f0)
    solved = array.solve(forces, np.zeros(3))
    # 1e-9 relative (issue 2): the solution is exact algebra, so only rounding remains; the
    # scale includes the centripetal terms, which the differences cancel but rounding does not.
    scale = max(np.linalg.norm(alpha), np.linalg.norm(w) ** 2, np.linalg.norm(f0) / 0.125, 1.0)
    assert np.allclose(solved, alpha, rtol=1e-9, atol=1e-9 * scale)


def test_thesis_placement_maps_the_named_channels(sim_rig):
    arm, index = thesis_placement(sim_rig.spec.accelerometers)
    assert arm == 0.125
    assert len(index) == 12


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def orientation(t, traj):
    yaw, pitch, roll, eta, eps = (f(t) for f in traj)
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll) @ rot_z(eta) @ rot_y(eps)


def numeric_body_rate(t, traj, h=1e-6):
    """Body angular velocity from finite differences of the orientation: [w]x = R^T dR/dt."""
    R = orientation(t, traj)
    dR = (orientation(t + h, traj) - orientation(t - h, traj)) / (2 * h)
    W = R.T @ dR
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


@pytest.mark.parametrize("seed", range(5))
def test_elevation_body_motion_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    amp = rng.uniform(-0.5, 0.5, 5)
    freq = rng.uniform(0.3, 3.0, 5)
    traj = [lambda t, a=a, f=f: a * math.sin(f * t + 0.3) for a, f in zip(amp, freq)]
    d1 = [lambda t, a=a, f=f: a * f * math.cos(f * t + 0.3) for a, f in zip(amp, freq)]
    d2 = [lambda t, a=a, f=f: -a * f * f * math.sin(f * t + 0.3) for a, f in zip(amp, freq)]
    t = rng.uniform(0, 5)

    def analytic(tt):
        e9 = [traj[i](tt) for i in range(3)] + [d1[i](tt) for i in range(3)] + [
            d2[i](tt) for i in range(3)]
        wb = [0.0] * 6
        base_rates(e9, wb)
        out = [0.0] * 9
        elevation_body_motion(e9, wb, traj[3](tt), d1[3](tt), d2[3](tt), traj[4](tt), d1[4](tt),
                              d2[4](tt), 9.81, out)
        return np.array(out)

    m = analytic(t)
    # finite-difference step 1e-6 s: truncation ~1e-12, rounding ~1e-10 -> 1e-7 is ample
    assert np.allclose(m[:3], numeric_body_rate(t, traj), atol=1e-7)
    h = 1e-5
    alpha_fd = (analytic(t + h)[:3] - analytic(t - h)[:3]) / (2 * h)
    assert np.allclose(m[3:6], alpha_fd, atol=1e-6)  # body-frame derivative of w equals alpha
    g_body = orientation(t, traj).T @ np.array([0.0, 0.0, 9.81])
    assert np.allclose(m[6:9], g_body, atol=1e-12)

"""Array kinematics (eqs. 2.10, 2.44-2.46) and the gimbal's kinematic chain."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.plant import dynamics as gd
from hil.estimation.kinematics import AccelerometerArray, specific_force
from hil.config.rigfile import thesis_placement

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


def chain(t, traj, d1, d2):
    """The plant kernels' kinematics of the elevation body at time t for joint trajectories."""
    bm = np.zeros((3, 6))
    for i in range(3):
        bm[0, i], bm[1, i], bm[2, i] = traj[i](t), d1[i](t), d2[i](t)
    R_B, w_B, a_B, a_O = np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3)
    gd.base_state(bm, R_B, w_B, a_B, a_O)
    q = np.array([traj[3](t), 0.0, traj[4](t), 0.0])
    qd = np.array([d1[3](t), 0.0, d1[4](t), 0.0])
    qdd = np.array([d2[3](t), 0.0, d2[4](t), 0.0])
    R, u, w, a0 = np.empty((4, 3, 3)), np.empty((4, 3)), np.empty((4, 3)), np.empty((4, 3))
    gd.chain_kinematics(q, qd, R_B, w_B, a_B, R, u, w, a0)
    alpha = a0[2] + u.T @ qdd
    return R[2], w[2], alpha


@pytest.mark.parametrize("seed", range(5))
def test_plant_kinematics_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    amp = rng.uniform(-0.5, 0.5, 5)
    freq = rng.uniform(0.3, 3.0, 5)
    traj = [lambda t, a=a, f=f: a * math.sin(f * t + 0.3) for a, f in zip(amp, freq)]
    d1 = [lambda t, a=a, f=f: a * f * math.cos(f * t + 0.3) for a, f in zip(amp, freq)]
    d2 = [lambda t, a=a, f=f: -a * f * f * math.sin(f * t + 0.3) for a, f in zip(amp, freq)]
    t = rng.uniform(0, 5)
    R, w, alpha = chain(t, traj, d1, d2)
    # orientation: base yaw-pitch-roll (2.50-2.52), then azimuth (2.53) and elevation (2.54)
    assert np.allclose(R, orientation(t, traj), atol=1e-12)
    # angular velocity from finite differences of the orientation: [w]x = dR/dt R^T (earth
    # axes); step 1e-6 s: truncation ~1e-12, rounding ~1e-10 -> 1e-7 is ample
    h = 1e-6
    dR = (orientation(t + h, traj) - orientation(t - h, traj)) / (2 * h)
    W = dR @ R.T
    assert np.allclose(w, [W[2, 1], W[0, 2], W[1, 0]], atol=1e-7)
    # angular acceleration: the derivative of the earth-axes angular velocity
    h = 1e-5
    alpha_fd = (chain(t + h, traj, d1, d2)[1] - chain(t - h, traj, d1, d2)[1]) / (2 * h)
    assert np.allclose(alpha, alpha_fd, atol=1e-6)

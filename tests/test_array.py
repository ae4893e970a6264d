"""The general least-squares array (eq. 2.13) and its thesis special case (eqs. 2.44-2.49)."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hil.config.array_geometry import ArrayGeometryError
from hil.estimation.kinematics import AccelerometerArray, specific_force
from hil.config.rigfile import thesis_placement


def random_rotation(rng):
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    return q if np.linalg.det(q) > 0 else -q


def channels(positions, rotations):
    """Triaxial sensors: one channel per sensor axis (rows of each rotation, in body axes)."""
    pos, dirs = [], []
    for p, rot in zip(positions, rotations):
        for k in range(3):
            pos.append(tuple(p))
            dirs.append(tuple(rot[k]))
    return pos, dirs


def measure(pos, dirs, w, a, f0):
    return np.array(
        [np.dot(u, specific_force(tuple(w), tuple(a), tuple(f0), r)) for r, u in zip(pos, dirs)]
    )


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_sensors=st.integers(4, 7))
def test_random_geometries_recover_the_angular_acceleration(seed, n_sensors):
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-0.3, 0.3, (n_sensors, 3))
    rotations = [random_rotation(rng) for _ in range(n_sensors)]
    pos, dirs = channels(positions, rotations)
    try:
        array = AccelerometerArray(pos, dirs)
    except ArrayGeometryError:
        assume(False)
    assume(np.linalg.cond(array.design) < 1e5)  # a valid, not nearly degenerate geometry
    w, a = rng.uniform(-20, 20, 3), rng.uniform(-500, 500, 3)
    f0 = rng.uniform(-30, 30, 3)
    solved = array.solve(measure(pos, dirs, w, a, f0), np.zeros(3))
    # 1e-9 relative (issue 3): exact algebra; rounding grows with the condition number (< 1e5)
    # and with the centripetal and gravity terms the solution must cancel
    scale = np.linalg.norm(a) + np.linalg.norm(w) ** 2 + np.linalg.norm(f0) / 0.1
    assert np.linalg.norm(solved - a) <= 1e-9 * scale


def test_thesis_placement_is_the_special_case_of_the_general_solver(sim_rig):
    spec = sim_rig.spec.accelerometers
    general = AccelerometerArray.from_spec(spec)
    arm, index = thesis_placement(spec)
    thesis = AccelerometerArray.thesis(arm, index)
    # the same linear map: equal to rounding of the pseudo-inverse (entries are 4 = 1/2r)
    assert np.allclose(general.matrix, thesis, atol=1e-12)
    assert [len(c) for c in general.affects] == [4, 4, 4]


def test_rate_magnitudes_eqs_2_47_to_2_49_match_the_gyros(sim_rig):
    array = AccelerometerArray.from_spec(sim_rig.spec.accelerometers)
    positions = {s.name: s.position_m for s in sim_rig.spec.accelerometers.sensors}
    pos = [tuple(positions[c.sensor]) for c in sim_rig.spec.accelerometers.channels]
    dirs = [tuple(np.eye(3)["xyz".index(c.axis)]) for c in sim_rig.spec.accelerometers.channels]
    w = np.array([0.8, -1.3, 2.1])
    f = measure(pos, dirs, w, np.array([3.0, -2.0, 5.0]), np.array([0.0, 0.0, 9.81]))
    assert np.allclose(array.rate_magnitudes(f), np.abs(w), rtol=1e-9)


def test_coplanar_array_is_refused():
    pos, dirs = channels([(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0), (0.1, 0.1, 0)], [np.eye(3)] * 4)
    with pytest.raises(ArrayGeometryError, match="non-coplanar"):
        AccelerometerArray(pos, dirs)

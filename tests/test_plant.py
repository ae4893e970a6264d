"""Physics of the software plant: friction with stiction, the coupled gimbal (2.84, 2.86) and its
uncoupled limit (2.92, 2.98)."""

import math

import numpy as np
import pytest

from hil.plant.model import BaseMotionArrays, GimbalPlant, PlantParameters

J_AZ = 0.031782 + 0.008195  # outer zz + inner zz: the 0.04 kg m^2 of 3.1.2.3


def plant_spec(sim_rig, coupled=True, diagonal=False, rigid=True, centred=False, **extra):
    pl = sim_rig.spec.plant
    az, el = pl.azimuth, pl.elevation
    upd_az, upd_el = {}, {}
    if diagonal:
        upd_az["inertia_kgm2"] = np.diag(np.diag(az.inertia_kgm2)).tolist()
        upd_el["inertia_kgm2"] = np.diag(np.diag(el.inertia_kgm2)).tolist()
    if rigid:
        upd_az["stiffness_nm_per_rad"] = upd_el["stiffness_nm_per_rad"] = 0.0
    if centred:
        upd_az["cog_m"] = upd_el["cog_m"] = [0.0, 0.0, 0.0]
    pl = pl.model_copy(
        update={
            "coupled": coupled,
            "drive_time_constant_s": 0.0,
            "azimuth": az.model_copy(update=upd_az),
            "elevation": el.model_copy(update=upd_el),
            **extra,
        }
    )
    return sim_rig.spec.model_copy(update={"plant": pl})


def make(spec, base=None, initial=(0.0, 0.0), substeps=2):
    return GimbalPlant(
        PlantParameters(spec), base or BaseMotionArrays([]), substeps, 1e-3, 8, initial
    )


def yaw(amp, freq):
    return BaseMotionArrays([(0, amp, 2 * math.pi * freq, 0.0)])


def test_torque_below_stiction_does_not_move_the_axis(sim_rig):
    p = make(plant_spec(sim_rig))
    for _ in range(1000):
        p.advance(0.139, 0.0)
    assert p.stuck[0] and p.q[0] == 0.0 and p.qd[0] == 0.0


def test_torque_above_stiction_accelerates_at_net_torque_over_inertia(sim_rig):
    p = make(plant_spec(sim_rig))
    for _ in range(100):  # 0.1 s
        p.advance(0.54, 0.0)
    a = (0.54 - 0.14) / J_AZ
    # semi-implicit Euler on constant acceleration: exact rate; angle high by a h t / 2
    assert p.qd[0] == pytest.approx(a * 0.1, rel=1e-9)
    assert p.q[0] == pytest.approx(0.5 * a * 0.1**2 + 0.5 * a * 5e-4 * 0.1, rel=1e-9)


def test_axis_sticks_at_reversal_and_stays(sim_rig):
    p = make(plant_spec(sim_rig))
    for _ in range(100):
        p.advance(0.54, 0.0)
    v0, q0 = float(p.qd[0]), float(p.q[0])
    for _ in range(400):
        p.advance(0.0, 0.0)
    assert p.stuck[0] and p.qd[0] == 0.0
    decel = 0.14 / J_AZ
    # stops after v0^2 / (2 a); the stop is taken at the end of the substep in which the rate
    # reverses, so the angle is within v0 h of the exact stop (h = 0.5 ms)
    assert p.q[0] == pytest.approx(q0 + v0 * v0 / (2 * decel), abs=abs(v0) * 5e-4)
    q_stop = float(p.q[0])
    for _ in range(200):
        p.advance(0.1, 0.0)  # below stiction: stays
    assert p.q[0] == q_stop


def test_frictionless_axis_keeps_its_inertial_rate_while_the_base_yaws(sim_rig):
    spec = sim_rig.spec.model_copy(
        update={
            "axes": sim_rig.spec.axes.model_copy(
                update={
                    "az": sim_rig.spec.axes.az.model_copy(
                        update={"coulomb_friction_nm": 0.0, "stiction_nm": 0.0}
                    )
                }
            )
        }
    )
    amp, w = 0.1, 2 * math.pi
    p = make(plant_spec(sim_rig.__class__(sim_rig.path, spec, "")), yaw(amp, 1.0))
    for _ in range(2250):
        p.advance(0.0, 0.0)
    # starts at zero relative rate, i.e. with the base's initial rate A w, and keeps it. 1e-6:
    # the relative rate is set to zero at each reversal (stick detection, here with zero
    # stiction) which perturbs it by at most |carrier accel| * h / 2 ~ 1e-3 * h per reversal
    assert p.truth[2] == pytest.approx(amp * w, rel=1e-6)
    # relative angle A w t - A sin(w t); the same perturbations integrated over the run
    t = 2.25
    assert p.q[0] == pytest.approx(amp * w * t - amp * math.sin(w * t), abs=5e-4 * amp * w * w * t)


def test_stuck_axis_is_carried_by_the_base(sim_rig):
    # J A w^2 = 0.04 * 0.01 * 39.5 = 0.016 N m < 0.14 N m stiction: moves with the base
    p = make(plant_spec(sim_rig), yaw(0.01, 1.0))
    for _ in range(1000):
        p.advance(0.0, 0.0)
    assert p.stuck[0] and p.q[0] == 0.0
    assert p.truth[2] == pytest.approx(0.01 * 2 * math.pi * math.cos(2 * math.pi), rel=1e-6)


def test_elevation_at_45_deg_changes_the_azimuth_inertia_as_eq_2_84(sim_rig):
    spec = plant_spec(sim_rig, diagonal=True, centred=True)
    el = np.diag(spec.plant.elevation.inertia_kgm2)
    jo3 = spec.plant.azimuth.inertia_kgm2[2][2]
    for deg in (0.0, 45.0, 90.0):
        eps = math.radians(deg)
        M = make(spec, initial=(0.0, eps)).mass_matrix()
        # eq. 2.84 at eps' = 0: M_IO3 = -(J_I1 sin^2 eps + J_I3 cos^2 eps) eta''
        expected = jo3 + el[0] * math.sin(eps) ** 2 + el[2] * math.cos(eps) ** 2
        assert M[0, 0] == pytest.approx(expected, rel=1e-12)
        assert M[2, 2] == pytest.approx(el[1], rel=1e-12)  # J_I2 (eq. 2.81)


def test_azimuth_rate_squared_term_of_eq_2_86(sim_rig):
    spec = plant_spec(sim_rig, diagonal=True, centred=True, gravity_mps2=0.0)
    eps, eta_dot = math.radians(30.0), 2.0
    p = make(spec, initial=(0.0, eps))
    p.state[5] = eta_dot
    p.state[9] = 0.0  # azimuth sliding
    _M, h = p.mass_and_bias()  # base at rest, no gravity
    el = np.diag(spec.plant.elevation.inertia_kgm2)
    # eq. 2.81: J_I2 eps'' + eta'^2 sin eps cos eps (J_I3 - J_I1) = T
    assert h[2] == pytest.approx(
        eta_dot**2 * math.sin(eps) * math.cos(eps) * (el[2] - el[0]), rel=1e-12
    )


def test_uncoupled_plants_are_the_limit_of_the_coupled_one(sim_rig):
    base = yaw(math.radians(4.75), 1.0)
    runs = []
    for coupled in (True, False):
        p = make(plant_spec(sim_rig, coupled=coupled, diagonal=True, centred=True), base)
        trace = []
        for k in range(3000):
            p.advance(0.3 * math.sin(2 * math.pi * 3 * k * 1e-3), 0.0)
            trace.append((p.q[0], p.truth[2]))
        runs.append(np.array(trace))
    # diagonal tensors, centred masses, zero elevation and yaw-only base: eq. 2.92 exactly
    # (the elevation inertia about z is lumped into the azimuth), to rounding
    assert np.allclose(runs[0], runs[1], rtol=0, atol=1e-12)


def test_unbalance_from_gravity_and_base_acceleration(sim_rig):
    spec = plant_spec(sim_rig, rigid=True)
    m_d = 3.4 * 0.004  # elevation mass times its COG offset above the axes' centre
    # gravity: m d g sin(eps) against 0.011 N m stiction -> holds at 0.5 deg, falls at 30 deg
    for deg, holds in ((0.5, True), (30.0, False)):
        p = make(spec, initial=(0.0, math.radians(deg)))
        for _ in range(200):
            p.advance(0.0, 0.0)
        assert bool(p.q[2] == math.radians(deg)) is holds, (
            deg,
            m_d * 9.81 * math.sin(math.radians(deg)),
        )
    # base surge acceleration a: torque m d a about the elevation axis (0.011 / m_d = 0.81 m/s^2)
    for accel, holds in ((0.5, True), (2.0, False)):
        w = 2 * math.pi * 1.0
        p = make(spec, BaseMotionArrays([(3, accel / w**2, w, math.pi / 2)]))
        for _ in range(300):
            p.advance(0.0, 0.0)
        assert bool(p.q[2] == 0.0) is holds, accel


def test_cogging_ripple_does_not_bias_the_friction_identification(sim_rig, tmp_path):
    from hil.identify.procedures import identify_friction
    from hil.config.rigfile import LoadedRig

    pl = sim_rig.spec.plant
    spec = sim_rig.spec.model_copy(
        update={
            "plant": pl.model_copy(
                update={
                    "azimuth": pl.azimuth.model_copy(
                        update={"cogging_nm": 0.03, "cogging_cycles_per_rev": 360}
                    )
                }
            )
        }
    )
    r = identify_friction(LoadedRig(sim_rig.path, spec, ""), "az")
    # the ripple (+-0.03 N m, one period per degree: Fig 3.4's fluctuating traces) cancels
    # between the legs compared at equal angles; 10 % as in issue 4's acceptance
    assert r["friction_nm"] == pytest.approx(0.140, rel=0.10)


def test_a_rig_without_a_plant_table_builds_no_plant(sim_rig):
    # validation requires [plant] for the simulated kinds; the model refuses a spec without one
    # (a bench spec) with its reason rather than failing on an attribute of None
    from hil.plant.model import PlantParameters

    bench_like = sim_rig.spec.model_copy(update={"plant": None})
    with pytest.raises(ValueError, match=r"no \[plant\] table"):
        PlantParameters(bench_like)

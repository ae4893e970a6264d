"""The rig file's standard-controller gains against the thesis's design rule (3.4: ~30 deg PM)."""

import pytest

from hil.loop_response import default_omega, margins, standard_open_loop


@pytest.mark.parametrize("axis", ["az", "el"])
def test_standard_gains_give_about_30_degrees_phase_margin(sim_rig, axis):
    spec = sim_rig.spec
    dt = 1.0 / spec.loop.rate_hz
    om = default_omega(dt)
    resp = standard_open_loop(om, dt, getattr(spec.axes, axis).inertia_kgm2,
                              getattr(spec.controllers.standard, axis), spec.estimator,
                              spec.plant.gyro_delay_s)
    m = margins(om, resp)
    # "about 30 deg" (issue 2; thesis 3.4 aims at 30 deg and reports 32 / 37 deg): +-5 deg
    assert 25 <= m["phase_margin_deg"] <= 35
    # thesis rule of thumb 6 dB, reported 4.5-6.5 dB: require a positive, usable margin
    assert m["gain_margin_db"] >= 4.0
    assert 20 <= m["crossover_hz"] <= 100

"""The rig file's standard-controller gains against the thesis's design rule (3.4: ~30 deg PM)."""

import pytest

from hil.loop_response import default_omega, margins, standard_open_loop


@pytest.mark.parametrize("axis", ["az", "el"])
def test_standard_gains_give_about_30_degrees_phase_margin(sim_rig, axis):
    spec = sim_rig.spec
    dt = 1.0 / spec.loop.rate_hz
    om = default_omega(dt)
    resp = standard_open_loop(om, spec, axis)
    m = margins(om, resp)
    # "about 30 deg" (issue 2; thesis 3.4 aims at 30 deg and reports 32 / 37 deg): 25-40 deg
    assert 25 <= m["phase_margin_deg"] <= 40
    # thesis rule of thumb 6 dB, reported 4.5 / 6.5 dB: at least 3.5 dB (the azimuth's 160 Hz
    # resonance takes the margin down, as on the thesis's azimuth)
    assert m["gain_margin_db"] >= 3.5
    assert 20 <= m["crossover_hz"] <= 100

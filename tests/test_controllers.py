"""The acceleration-feedback controllers on the simulated rig (issue 5, items 1 and 4)."""

import json
import math

import numpy as np
import pytest

from tests.conftest import invoke_hil

from hil.control.design import lte_filter
from hil.record.mcap_read import read_run


def test_lte_filter_is_the_thesis_butterworth(sim_rig):
    from scipy import signal

    sos = lte_filter(sim_rig.spec, 1e-3)
    # pass 60 Hz (3 dB), stop 120 Hz (40 dB) at 1 kHz: scipy's order selection gives order 8
    w, h = signal.sosfreqz(sos, worN=[60.0, 120.0], fs=1000.0)
    assert 20 * np.log10(abs(h[0])) >= -3.0 - 1e-9 and 20 * np.log10(abs(h[1])) <= -40.0
    assert 2 * len(sos) == 8


def test_lte_beats_standard_at_1hz_azimuth(closed_loop):
    out = {
        name: closed_loop(name, "yaw-1hz", 10.0)[1]["stabilization_std_urad"]
        for name in ("standard", "lte")
    }
    assert out["lte"] < out["standard"]  # the thesis's order (Table 3.2: 22 < 31)


def test_the_four_controllers_order_as_the_thesis_at_1hz_azimuth(closed_loop):
    std = {
        name: closed_loop(name, "yaw-1hz", 20.0, seed=1)[1]["stabilization_std_urad"]
        for name in ("standard", "lte", "accel-loop", "sdf-lqr")
    }
    # Table 3.2, azimuth, 1 Hz: 14 <= 16 < 22 < 31 urad
    assert std["sdf-lqr"] <= std["accel-loop"] < std["lte"] < std["standard"], std


def test_the_direct_loop_is_what_hil_run_assembles(closed_loop, tmp_path):
    # the fixture and the command give the same figure, to the last bit
    res = invoke_hil(
        "run --axis el --profile pitch-2hz --controller sdf-lqr --duration 5 --json --log",
        tmp_path / "x.mcap",
    )
    assert res.exit_code == 0, res.output
    rows, summary = closed_loop("sdf-lqr", "pitch-2hz", 5.0, axis="el")
    assert summary["stabilization_std_urad"] == json.loads(res.output)["stabilization_std_urad"]
    assert len(rows) == 5000


@pytest.mark.parametrize("controller", ["lte", "accel-loop", "sdf-lqr", "dob", "dob-ff"])
def test_saturation_switches_to_standard_within_a_tick_without_a_torque_step(tmp_path, controller):
    plan = tmp_path / "sat.toml"
    # P1.y (channel 4 of the shipped rig) feeds alpha_z, the azimuth's acceleration
    plan.write_text(
        '[[faults]]\nkind = "channel_saturated"\nchannel = 4\nstart_s = 2.0\nend_s = 3.0\n'
    )
    log = tmp_path / "c.mcap"
    res = invoke_hil(
        "run --axis az --profile yaw-1hz --controller",
        controller,
        "--duration 4 --faults",
        plan,
        "--json --log",
        log,
    )
    assert res.exit_code == 0, res.output
    topics, meta = read_run(log)
    tick = topics["/hil/tick"]
    t = tick["t"] - tick["t"][0]
    mode = tick["az_controller_mode"]
    sat = (t >= 2.0) & (t < 3.0)
    # dob-ff runs the standard law (mode 2) until the base has driven its bearing past 0.01
    # rad/s, which the 1 Hz yaw does within its first tenth of a second
    first = int(np.argmax(mode == 0))
    assert (mode[:first] == 2).all() and (first == 0 or controller == "dob-ff")
    assert t[first] < 0.1
    # the same tick: every saturated sample runs the fallback, every other one the own law
    assert (mode[sat] == 1).all() and (mode[first:][~sat[first:]] == 0).all()
    torque = tick["az_torque"]
    limit = 10.0 * 0.93
    k = int(np.argmax(sat))
    step = abs(torque[k] - torque[k - 1])
    typical = np.percentile(np.abs(np.diff(torque[:k])), 99)
    # bumpless: no step beyond 5 % of the torque limit (issue 5's acceptance)
    assert step < 0.05 * limit, (step, typical)
    events = list(meta["events"].values())
    assert any("fallback to standard" in e for e in events)
    assert any(f"back to {controller}" in e for e in events)


def test_friction_feedforward_follows_the_bearing_and_knows_when_it_is_driven():
    from hil.control.laws import CoulombFrictionFeedforward

    dt = 1e-3
    ff = CoulombFrictionFeedforward(
        0.14, band_radps=1e-3, lead_s=1e-3, engage_radps=0.01, hold_s=0.5, dt=dt
    )
    angle = 0.0
    for _ in range(10):  # sliding at +0.05 rad/s: the whole Coulomb torque, same sign
        angle += 0.05 * dt
        t = ff.step(angle)
    assert t == pytest.approx(0.14) and ff.driven
    angle += 0.5e-3 * dt  # inside the band: proportional (0.5e-3 / 1e-3), lead of a
    t = ff.step(angle)  # decelerating bearing included: v^ = v + (v - v_prev) lead / dt
    v, v_prev = 0.5e-3, 0.05
    assert t == pytest.approx(0.14 * max(-1.0, min(1.0, (v + (v - v_prev)) / 1e-3)))
    # at rest the held peak decays as exp(-t / 0.5 s): below 0.01 rad/s after 0.5 ln 5 = 0.80 s
    n = 0
    while ff.driven:
        ff.step(angle)
        n += 1
    assert n * dt == pytest.approx(0.5 * math.log(0.05 / 0.01), abs=2e-3)
    assert ff.step(angle) == 0.0


def test_with_friction_fed_forward_the_observer_estimates_only_the_models_error():
    """A rigid axis held still while its bearing slides at +0.2 rad/s (the base turning under
    it): the plant's friction is -0.14 N m; the model's 0.10 N m is fed forward, the observer
    gets the rest."""
    from hil.control.design import binomial_q
    from hil.control.laws import (
        CoulombFrictionFeedforward,
        LoadTorqueController,
        StandardController,
    )

    dt, J = 1e-3, 0.04

    def settle(friction):
        std = StandardController(10.0, 1000.0, 40000.0, dt, 9.3)
        ctl = LoadTorqueController(std, J, binomial_q(40.0, 1, dt), 1.0, friction=friction)
        w = rel = torque = 0.0
        for _ in range(3000):
            rel += 0.2 * dt  # the encoder angle
            accel = (torque - 0.14) / J  # J alpha = T_m + D, D = -F_c
            w += accel * dt
            torque = ctl.step(w, accel, True, 0.0, rel_angle=rel)
        return ctl

    plain = settle(None)
    assert plain.estimate == pytest.approx(-0.14, abs=2e-3)  # dob: the whole friction
    fed = settle(CoulombFrictionFeedforward(0.10, 1e-3, 0.0, 0.01, 0.5, dt))
    assert fed.friction.torque == pytest.approx(0.10)
    assert fed.estimate == pytest.approx(-0.04, abs=2e-3)  # dob-ff: what the model misses
    assert fed.torque == pytest.approx(0.14, abs=2e-3)  # both hold the axis against it
    assert plain.torque == pytest.approx(0.14, abs=2e-3)


def test_dob_ff_leaves_a_bearing_the_base_does_not_turn_to_the_standard_law(tmp_path):
    # pitch motion turns the elevation bearing, not the azimuth one
    log = tmp_path / "p.mcap"
    res = invoke_hil(
        "run --axis el --profile pitch-1hz --controller dob-ff --duration 3 --json --log", log
    )
    assert res.exit_code == 0, res.output
    tick = read_run(log)[0]["/hil/tick"]
    t = tick["t"] - tick["t"][0]
    late = t > 0.2
    assert (tick["az_controller_mode"] == 2).all()
    assert (tick["el_controller_mode"][late] == 0).all()
    events = list(read_run(log)[1]["events"].values())
    assert any("az" in e and "bearing not driven" in e for e in events)

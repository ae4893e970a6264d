"""The acceleration-feedback controllers on the simulated rig (issue 5, items 1 and 4)."""

import json
import math

import numpy as np
import pytest

from tests.conftest import invoke_hil

from hil.control.kinds.lte import lte_filter
from hil.record.mcap_read import read_run


def test_lte_filter_is_the_thesis_butterworth(sim_rig):
    from scipy import signal

    sos = lte_filter(sim_rig.spec, 1e-3)
    # pass 60 Hz (3 dB), stop 120 Hz (40 dB) at 1 kHz: scipy's order selection gives order 8
    w, h = signal.sosfreqz(sos, worN=[60.0, 120.0], fs=1000.0)
    assert 20 * np.log10(abs(h[0])) >= -3.0 - 1e-9 and 20 * np.log10(abs(h[1])) <= -40.0
    assert 2 * len(sos) == 8


_AZIMUTH_1HZ: dict = {}


@pytest.fixture
def azimuth_1hz(closed_loop):
    """The four thesis controllers at 1 Hz on the azimuth of the main job's rig (its designs
    calibrated on that column, within the thesis's margins), run once for the module's tests."""
    if not _AZIMUTH_1HZ:
        from hil.config.rigfile import load_rig
        from tests.conftest import PROFILES

        spec = load_rig(PROFILES / "rigs" / "simulated-thesis.toml").spec
        for name in ("standard", "lte", "accel-loop", "sdf-lqr"):
            _AZIMUTH_1HZ[name] = closed_loop(name, "yaw-1hz", 20.0, seed=1, spec=spec)[1][
                "stabilization_std_urad"
            ]
    return _AZIMUTH_1HZ


def test_lte_beats_standard_at_1hz_azimuth(azimuth_1hz):
    assert azimuth_1hz["lte"] < azimuth_1hz["standard"]  # the thesis's order (Table 3.2: 22 < 31)


def test_the_controllers_order_as_the_thesis_at_1hz_azimuth(azimuth_1hz):
    std = azimuth_1hz
    # Table 3.2, azimuth, 1 Hz: 14 <= 16 < 22 < 31 urad; the main job's designs, calibrated on
    # this column within the thesis's margins: accel-loop < lte < standard (18.6 < 24.1 < 31.5
    # by the loop model)
    assert std["accel-loop"] < std["lte"] < std["standard"], std


@pytest.mark.xfail(
    strict=True,
    reason="issue 22, not met: the azimuth sdf-lqr has no design within 24 +- 3 deg / 3 +- 1 dB; "
    "at the 3 dB floor its lowest 1 Hz cell is 23.9 urad (loop model) against the accel-loop's "
    "18.6 (docs/table-3.2.md)",
)
def test_sdf_lqr_is_at_or_below_the_accel_loop_at_1hz_azimuth(azimuth_1hz):
    assert azimuth_1hz["sdf-lqr"] <= 1.1 * azimuth_1hz["accel-loop"]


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
    # dob-ff runs the standard law (mode 2) until the base drives its bearing (0.002 rad/s of
    # base rate about the axis), which the 1 Hz yaw does within its first tenth of a second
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
        0.14, band_radps=1e-3, lead_s=1e-3, engage_radps=4e-4, hold_s=0.5, dt=dt
    )
    angle, steps = 0.0, 0
    while not ff.engaged:  # the base turns under a still payload at 0.05 rad/s
        angle += 0.05 * dt
        t = ff.step(angle, 0.0)
        steps += 1
    # the base's rate through the 5 Hz gate filter, 0.05 (1 - (1 - k)^n) with k = 1 - e^(-w dt),
    # passes 4e-4 rad/s; the first sample primes the encoder difference, and the gyro path's
    # alignment (1.5 ms by default) delays the encoder's rate
    k = 1 - math.exp(-2 * math.pi * 5 * dt)
    assert steps == 1 + math.ceil(math.log(1 - 4e-4 / 0.05) / math.log(1 - k))
    for _ in range(60):  # the weight ramps in over 50 ms: no torque step at the switch
        angle += 0.05 * dt
        t_prev, t = t, ff.step(angle, 0.0)
        assert abs(t - t_prev) <= 0.14 * dt / 0.05 + 1e-12
    assert t == pytest.approx(0.14) and ff.driven
    for _ in range(2000):  # the base slows to 0.5e-3 rad/s: inside the band, proportional
        angle += 0.5e-3 * dt
        t = ff.step(angle, 0.0)
    assert t == pytest.approx(0.14 * 0.5e-3 / 1e-3, rel=1e-3)
    for _ in range(200):  # the payload commanded to turn with the base (rate_ref = its rate):
        t = ff.step(angle, 0.5e-3, rate_ref=0.5e-3)  # the bearing stops, no friction to feed
    assert t == pytest.approx(0.0, abs=1e-3 * 0.14)
    # at rest the gate releases (level below half the engage rate), then the weight ramps out
    n = 0
    while ff.driven:
        ff.step(angle, 0.0)
        n += 1
        assert n < 10000
    assert 0.5 < n * dt < 3.0 and ff.switches == 2
    assert ff.step(angle, 0.0) == 0.0


def test_friction_feedforward_gate_ignores_a_hunting_bearing_and_does_not_chatter():
    from hil.control.laws import CoulombFrictionFeedforward

    dt = 1e-3
    ff = CoulombFrictionFeedforward(0.14, 1e-3, 1e-3, engage_radps=0.002, hold_s=0.5, dt=dt)
    # a stick-slip hunt on a still base (README: 7.8 Hz, ~3e-3 rad/s): payload and bearing
    # move together, so the inertial rate is the bearing's and the base's rate is zero
    for k in range(20000):
        w = 3e-3 * math.cos(2 * math.pi * 7.8 * k * dt)
        ff.step(3e-3 / (2 * math.pi * 7.8) * math.sin(2 * math.pi * 7.8 * k * dt), w)
        assert not ff.engaged
    # slow ship-like yaw (0.05 Hz, 3 deg p-p: 0.0082 rad/s peak) with gyro-like noise: engaged
    # once; the held peak (2 s) and the hysteresis bridge the reversals. With a 0.5 s hold it
    # would release and engage again at every reversal (13 switches in 60 s)
    ff = CoulombFrictionFeedforward(0.14, 1e-3, 1e-3, engage_radps=0.002, hold_s=2.0, dt=dt)
    rng = np.random.default_rng(1)
    amp = math.radians(1.5)
    for k in range(60000):
        t = k * dt
        base = amp * math.sin(2 * math.pi * 0.05 * t)
        ff.step(-base, 1.3e-3 * rng.standard_normal())  # the payload held still inertially
    assert ff.switches == 1 and ff.engaged


def test_with_friction_fed_forward_the_observer_estimates_only_the_models_error():
    """A rigid axis held still while its bearing slides at +0.2 rad/s (the base turning under
    it): the plant's friction is -0.14 N m; the model's 0.10 N m is fed forward, the observer
    gets the rest."""
    from hil.control.kinds.dob import binomial_q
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


def test_every_kinds_law_is_a_controller_that_resets_to_how_it_was_built(sim_rig):
    """reset() returns every state (integrators, filters, delay lines, the friction gate) to
    the built law's: after any history, the same inputs give the same torques bit for bit."""
    import numpy as np

    from hil.config.controllers import configured
    from hil.control.design import make_controller
    from hil.control.kind import Controller

    rng = np.random.default_rng(3)
    inputs = [
        (float(w), float(a), bool(v), 0.0, float(th))
        for w, a, v, th in zip(
            rng.normal(0, 0.05, 400),
            rng.normal(0, 5.0, 400),
            rng.random(400) > 0.1,  # the array invalid now and then: the fallback and back
            np.cumsum(rng.normal(0, 1e-3, 400)),
        )
    ]
    names = configured(sim_rig.spec)
    assert len(names) == 7
    for name in names:
        for axis in ("az", "el"):
            used = make_controller(name, axis, sim_rig.spec, 1e-3)
            fresh = make_controller(name, axis, sim_rig.spec, 1e-3)
            assert isinstance(used, Controller), name
            built = fresh.state()
            for x in inputs:
                used.step(*x)
            assert used.state() != built, (name, axis)  # the history moved it
            used.reset()
            assert used.state() == built and used.mode == 0, (name, axis)
            again = [used.step(*x) for x in inputs]
            assert again == [fresh.step(*x) for x in inputs], (name, axis)

"""The acceleration-feedback controllers on the simulated rig (issue 5, items 1 and 4)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from hil.cli import main
from hil.controller_design import lte_filter
from hil.mcap_read import read_run


def test_lte_filter_is_the_thesis_butterworth(sim_rig):
    from scipy import signal

    sos = lte_filter(sim_rig.spec, 1e-3)
    # pass 60 Hz (3 dB), stop 120 Hz (40 dB) at 1 kHz: scipy's order selection gives order 8
    w, h = signal.sosfreqz(sos, worN=[60.0, 120.0], fs=1000.0)
    assert 20 * np.log10(abs(h[0])) >= -3.0 - 1e-9 and 20 * np.log10(abs(h[1])) <= -40.0
    assert 2 * len(sos) == 8


def test_lte_beats_standard_at_1hz_azimuth(tmp_path):
    out = {}
    for name in ("standard", "lte"):
        res = CliRunner().invoke(main, ["run", "--axis", "az", "--profile", "yaw-1hz",
                                        "--controller", name, "--duration", "10", "--json",
                                        "--log", str(tmp_path / f"{name}.mcap")])
        assert res.exit_code == 0, res.output
        out[name] = json.loads(res.output)["stabilization_std_urad"]
    assert out["lte"] < out["standard"]  # the thesis's order (Table 3.2: 22 < 31)


def test_the_four_controllers_order_as_the_thesis_at_1hz_azimuth(tmp_path):
    std = {}
    for name in ("standard", "lte", "accel-loop", "sdf-lqr"):
        res = CliRunner().invoke(main, ["run", "--axis", "az", "--profile", "yaw-1hz",
                                        "--controller", name, "--duration", "20", "--seed", "1",
                                        "--json", "--log", str(tmp_path / f"{name}.mcap")])
        assert res.exit_code == 0, res.output
        std[name] = json.loads(res.output)["stabilization_std_urad"]
    # Table 3.2, azimuth, 1 Hz: 14 <= 16 < 22 < 31 urad
    assert std["sdf-lqr"] <= std["accel-loop"] < std["lte"] < std["standard"], std


@pytest.mark.parametrize("controller", ["lte", "accel-loop", "sdf-lqr", "dob"])
def test_saturation_switches_to_standard_within_a_tick_without_a_torque_step(tmp_path,
                                                                             controller):
    plan = tmp_path / "sat.toml"
    # P1.y (channel 4 of the shipped rig) feeds alpha_z, the azimuth's acceleration
    plan.write_text('[[faults]]\nkind = "channel_saturated"\nchannel = 4\nstart_s = 2.0\n'
                    'end_s = 3.0\n')
    log = tmp_path / "c.mcap"
    res = CliRunner().invoke(main, ["run", "--axis", "az", "--profile", "yaw-1hz", "--controller",
                                    controller, "--duration", "4", "--faults", str(plan),
                                    "--json", "--log", str(log)])
    assert res.exit_code == 0, res.output
    topics, meta = read_run(log)
    tick = topics["/hil/tick"]
    t = tick["t"] - tick["t"][0]
    mode = tick["az_controller_mode"]
    sat = (t >= 2.0) & (t < 3.0)
    # the same tick: every saturated sample runs the fallback, every other one the LTE
    assert (mode[sat] == 1).all() and (mode[~sat] == 0).all()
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

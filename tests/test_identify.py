"""Identification procedures on the simulated rig (thesis 3.1) and the platform envelope."""

import hashlib
import json

import pytest

from tests.conftest import hil_argv
from numpy.lib.recfunctions import repack_fields
from click.testing import CliRunner

from hil.cli.main import main
from hil.record.mcap_read import read_run

from .conftest import PROFILES


def cli_json(*args):
    res = CliRunner().invoke(main, [*args, "--json"])
    assert res.exit_code == 0, res.output
    return json.loads(res.output)


@pytest.mark.parametrize("axis,gain_db,inertia", [("az", 62.5, 0.04), ("el", 59.0, 0.0117)])
def test_sweep_reproduces_the_thesis_bode_plots(tmp_path, axis, gain_db, inertia):
    r = cli_json("identify", "sweep", "--axis", axis, "--plot", str(tmp_path / "s.png"))
    # issue 4's acceptance: 1.5 dB on the gain (the thesis reads it off a plot), 5 % on inertia
    assert r["low_freq_gain_db"] == pytest.approx(gain_db, abs=1.5)
    assert r["inertia_kgm2"] == pytest.approx(inertia, rel=0.05)
    if axis == "az":  # resonance from the motor-to-sensor compliance (Fig 3.2, 3.3.6)
        # "near 160 Hz": issue 15's 150-170 Hz (the sweep's grid is 3 % wide there)
        assert any(150 <= f <= 170 for f in r["peaks_hz"])
    else:  # anti-resonance then resonance from the compliant appendage (Fig 3.3)
        notch = [f for f in r["notches_hz"] if 55 <= f <= 75]
        peak = [f for f in r["peaks_hz"] if 55 <= f <= 75]
        assert notch and peak and notch[0] < peak[0]
    assert (tmp_path / "s.png").stat().st_size > 10000
    # the phase slope is the end-to-end delay the thesis reads off Figs 3.2-3.3 as ~1.5 ms
    # (3.3.4): the rig file's budget of hold, drive, accelerometer lag and transport sums to
    # 1.51 ms; the structural modes add their own phase below 40 Hz (the azimuth's lag, the
    # elevation's anti-resonance lead: 1.56 and 1.40 ms here), hence issue 15's 1.35-1.75 ms
    assert 1.35 <= r["delay_ms"] <= 1.75


@pytest.mark.parametrize("axis,friction", [("az", 0.140), ("el", 0.011)])
def test_friction_identification_recovers_the_thesis_values(axis, friction):
    r = cli_json("identify", "friction", "--axis", axis)
    assert r["friction_nm"] == pytest.approx(friction, rel=0.10)  # issue 4: within 10 %


def test_profile_beyond_the_envelope_is_reported_and_refused(tmp_path):
    bench = PROFILES / "rigs" / "bench.toml"
    res = CliRunner().invoke(
        main, ["check", "--rig", str(bench), str(PROFILES / "disturbances" / "yaw-1hz.toml")]
    )
    assert res.exit_code == 2
    assert "yaw acceleration peak 187.5 deg/s^2 beyond +-140 deg/s^2" in res.output
    # a simulated rig with the same envelope refuses to run it, and runs it with the override
    sim = (PROFILES / "rigs" / "simulated.toml").read_text()
    envelope = bench.read_text().split("[platform]", 1)[1].split("[daq]", 1)[0]
    rig = tmp_path / "sim-platform.toml"
    rig.write_text(sim + "\n[platform]" + envelope)
    args = hil_argv(
        "run --rig", rig, "--axis az --profile yaw-1hz --duration 2 --log", tmp_path / "r.mcap"
    )
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 2 and "platform.yaw.acceleration" in res.output
    assert not (tmp_path / "r.mcap").exists()  # refused before anything ran
    res = CliRunner().invoke(main, args + ["--allow-envelope", "--json"])
    assert res.exit_code == 0, res.output
    _, meta = read_run(tmp_path / "r.mcap")
    assert "187.5" in meta["run"]["envelope_violations"]
    # a profile inside the envelope passes the check (every Table 3.1 profile exceeds Table 4.1
    # somewhere: even 0.5 Hz at 20 deg p-p peaks at 31.4 deg/s against 30)
    slow = tmp_path / "yaw-slow.toml"
    slow.write_text(
        'name = "yaw-slow"\nkind = "sinusoid"\nmotion = "yaw"\nfrequency_hz = 0.2\n'
        "amplitude_pp_deg = 10.0\n"
    )
    res = CliRunner().invoke(main, ["check", "--rig", str(bench), str(slow)])
    assert res.exit_code == 0 and "inside" in res.output


def test_same_seed_same_file_hash_of_the_raw_signals(tmp_path):
    hashes = []
    for name in ("a", "b"):
        log = tmp_path / f"{name}.mcap"
        cli_json(
            "run",
            "--axis",
            "el",
            "--profile",
            "pitch-2hz",
            "--duration",
            "3",
            "--seed",
            "9",
            "--log",
            str(log),
        )
        topics, _ = read_run(log)
        tick = topics["/hil/tick"]
        raw = repack_fields(tick[["t", "accel_v", "gyro_dps", "encoder_counts", "status"]])
        hashes.append(hashlib.sha256(raw.tobytes()).hexdigest())
    assert hashes[0] == hashes[1]


def test_fault_plan_is_applied_and_checked(tmp_path):
    plan = tmp_path / "faults.toml"
    plan.write_text(
        '[[faults]]\nkind = "channel_dropped"\nchannel = 4\nstart_s = 0.5\n'
        'end_s = 1.0\n\n[[faults]]\nkind = "gyro_frame_loss"\nstart_s = 1.2\n'
        "end_s = 1.2035\n"
    )  # 4 stale ticks: below safety.max_stale_ticks = 5
    res = CliRunner().invoke(main, ["check", str(plan)])
    assert res.exit_code == 0 and "2 faults" in res.output
    log = tmp_path / "f.mcap"
    cli_json(*hil_argv("run --axis az --profile yaw-1hz --duration 2 --faults", plan, "--log", log))
    tick = read_run(log)[0]["/hil/tick"]
    t = tick["t"] - tick["t"][0]
    dropped = (t >= 0.5) & (t < 1.0)
    assert (tick["accel_v"][dropped, 4] == 0.0).all() and (tick["accel_v"][~dropped, 4] != 0).all()
    stale = (tick["status"] & 4) != 0  # GYRO_STALE
    assert stale.sum() == 4 and (t[stale] >= 1.2).all() and (t[stale] < 1.2035).all()
    bad = tmp_path / "bad.toml"
    bad.write_text('[[faults]]\nkind = "channel_stuck"\n')
    res = CliRunner().invoke(main, ["check", str(bad)])
    assert res.exit_code == 2 and "needs channel" in res.output

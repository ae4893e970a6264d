"""Disturbance profiles beyond Table 3.1: chirps, band-limited random and recorded motion."""

import math

import numpy as np
import pytest
from scipy.signal import welch

from hil.profiles.envelope import check_envelope, profile_peaks
from hil.profiles.loader import find_profile, load_profile, parse_profile, profile_files
from hil.profiles.profile import TABLE_DT, Profile
from hil.units import DEG
from hil.config.validation import ConfigError


def test_every_shipped_profile_loads_and_builds_its_base_motion():
    names = set()
    for path in profile_files():
        prof = load_profile(path)
        base = prof.base_arrays()
        assert base.active_dofs(), prof.name
        names.add(prof.kind)
    assert names == {"sinusoid", "sines", "chirp", "random", "recorded"}


def chirp(**fields) -> Profile:
    """A chirp profile (2 deg peak to peak on the yaw axis unless ``fields`` say otherwise)."""
    return parse_profile({"name": "c", "kind": "chirp", "amplitude_pp_deg": 2.0, **fields})


def test_linear_chirp_sweeps_its_instantaneous_frequency():
    p = chirp(motion="yaw", f_start_hz=1.0, f_end_hz=9.0, sweep_s=8.0, taper_s=0.5)
    pos, vel, acc = p.tables()["yaw"]
    t = np.arange(pos.size) * TABLE_DT
    # at mid-sweep (t = 4 s) the instantaneous frequency is 5 Hz: |acc| / |pos| peaks ~ (2 pi 5)^2
    mid = (t > 3.9) & (t < 4.1)
    w2 = np.abs(acc[mid]).max() / np.abs(pos[mid]).max()
    assert w2 == pytest.approx((2 * math.pi * 5) ** 2, rel=0.05)  # 5 %: +-0.1 s window of a sweep
    assert np.abs(pos).max() == pytest.approx(1.0 * DEG, rel=1e-3)
    # tapered both ends: rate ~1e-7 of its 1 rad/s peak at the ends (one-sided differences)
    assert pos[0] == 0 and abs(vel[0]) < 1e-6 and abs(vel[-1]) < 1e-6


def test_log_chirp_and_the_rate_and_acceleration_are_derivatives_of_the_position():
    p = chirp(
        motion="pitch", f_start_hz=0.5, f_end_hz=10.0, sweep_s=10.0, law="log", amplitude_pp_deg=1.0
    )
    pos, vel, acc = p.tables()["pitch"]
    # trapezoid integration of the tabulated rate gives the position back to 1e-3 of its range
    # (the trapezoid rule's own error at 1 ms is (w h)^2 / 12 = 3.3e-4 at 10 Hz)
    pos_from_vel = np.concatenate([[0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * TABLE_DT)])
    assert np.abs(pos_from_vel - pos).max() < 1e-3 * np.abs(pos).max()
    vel_from_acc = np.concatenate([[0], np.cumsum(0.5 * (acc[1:] + acc[:-1]) * TABLE_DT)])
    assert np.abs(vel_from_acc - vel).max() < 1e-3 * np.abs(vel).max()


def test_random_profile_is_band_limited_reproducible_and_has_its_rms():
    kw = dict(
        name="r",
        kind="random",
        motion="yaw",
        rms_deg=0.5,
        band_hz=(1.0, 4.0),
        length_s=40.0,
        taper_s=0.0,
    )
    a = parse_profile({**kw, "seed": 3}).tables()["yaw"][0]
    b = parse_profile({**kw, "seed": 3}).tables()["yaw"][0]
    c = parse_profile({**kw, "seed": 4}).tables()["yaw"][0]
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.std(a) == pytest.approx(0.5 * DEG, rel=1e-3)  # scaled on the 4x finer grid
    f, p = welch(a, fs=1 / TABLE_DT, nperseg=8192)
    inside = p[(f > 1.2) & (f < 3.8)].mean()
    outside = p[(f > 6) & (f < 100)].mean()
    assert outside < 1e-4 * inside  # leakage of Welch's Hann window only


def test_recorded_profile_reads_a_csv_and_differentiates_it(tmp_path):
    t = np.arange(0, 10.0, 0.005)
    f = 1.5
    with open(tmp_path / "rec.csv", "w") as fh:
        fh.write("# a comment line\ntime_s,pitch_deg,z_m\n")
        for ti in t:
            fh.write(f"{ti:.4f},{2.0 * math.sin(2 * math.pi * f * ti):.6f},0.001\n")
    (tmp_path / "rec.toml").write_text(
        'name = "rec"\nkind = "recorded"\nfile = "rec.csv"\ntaper_s = 0.0\n'
    )
    prof = load_profile(tmp_path / "rec.toml")
    tables = prof.tables()
    assert set(tables) == {"pitch", "heave"}
    pos, vel, acc = tables["pitch"]
    w = 2 * math.pi * f
    mid = slice(1000, 8000)
    tt = np.arange(pos.size) * TABLE_DT
    # cubic spline of 5 ms samples: rate within 0.5 % and acceleration within 2 % of the exact
    # derivatives of the recorded sine (spline error ~ (w h)^2)
    assert np.abs(vel[mid] - 2 * DEG * w * np.cos(w * tt[mid])).max() < 5e-3 * 2 * DEG * w
    assert np.abs(acc[mid] + 2 * DEG * w * w * np.sin(w * tt[mid])).max() < 2e-2 * 2 * DEG * w * w
    peaks = profile_peaks(prof)
    assert peaks["pitch"][3] == pytest.approx(2 * w * w / DEG * DEG, rel=0.02)


@pytest.mark.parametrize(
    "header, problem",
    [
        ("time_s,pitch_deg,wobble", "unknown: wobble"),
        ("pitch_deg,yaw_deg", "one time column"),
    ],
)
def test_bad_recording_names_the_file_and_the_column(tmp_path, header, problem):
    (tmp_path / "bad.csv").write_text(header + "\n0,1,2\n1,2,3\n")
    (tmp_path / "bad.toml").write_text('name = "bad"\nkind = "recorded"\nfile = "bad.csv"\n')
    with pytest.raises(ConfigError) as exc:
        load_profile(tmp_path / "bad.toml").tables()
    assert "bad.csv" in str(exc.value) and problem in str(exc.value)


def test_missing_fields_of_a_chirp_are_named(tmp_path):
    (tmp_path / "c.toml").write_text(
        'name = "c"\nkind = "chirp"\nmotion = "yaw"\nf_start_hz = 1.0\namplitude_pp_deg = 1.0\n'
    )
    with pytest.raises(ConfigError) as exc:
        load_profile(tmp_path / "c.toml")
    assert "c.toml" in str(exc.value) and "f_end_hz" in str(exc.value)


def test_the_plant_follows_the_table(sim_rig):
    prof = find_profile("yaw-random-0.2-3hz")
    base = prof.base_arrays()
    pos, vel, acc = prof.tables()["yaw"]
    k = 12345
    s = base.sample(k * TABLE_DT)
    assert s[0, 0] == pytest.approx(pos[k]) and s[1, 0] == pytest.approx(vel[k])
    s = base.sample((k + 0.25) * TABLE_DT)  # linear interpolation between samples
    assert s[2, 0] == pytest.approx(0.75 * acc[k] + 0.25 * acc[k + 1])
    late = base.sample(1e6)
    assert late[0, 0] == pytest.approx(pos[-1]) and late[1, 0] == pytest.approx(vel[-1], abs=1e-9)


def test_tabulated_profiles_are_checked_against_the_platform_envelope():
    from hil.config.rigfile import load_rig
    from tests.conftest import PROFILES

    bench = load_rig(PROFILES / "rigs" / "bench.toml")
    v = check_envelope(find_profile("yaw-chirp-1-20hz"), bench.spec.platform)
    assert any("yaw acceleration" in x for x in v)  # 395 deg/s^2 at 20 Hz against 140
    assert check_envelope(find_profile("pitch-chirp-0.5-5hz"), None) == []


@pytest.mark.parametrize("f", [0.5, 1.0, 2.0, 5.0, 10.0])
def test_platform_pitch_profiles_surge_with_the_pitch_about_a_centre_below(f):
    # issue 15's Table 4.2 runs: the pitch of Table 3.1 about a centre 0.3 m below the axes, so
    # the axes surge by 0.3 m x the pitch angle, in phase (small-angle, first order)
    plain, platform = find_profile(f"pitch-{f:g}hz"), find_profile(f"pitch-{f:g}hz-platform")
    t = np.linspace(0.0, 2.0 / f, 401)
    a, b = plain.base_arrays(), platform.base_arrays()
    # rows: value, rate, acceleration; columns: yaw, pitch, roll, surge, sway, heave
    pitch = np.array([a.sample(x)[0, 1] for x in t])
    assert np.allclose([b.sample(x)[0, 1] for x in t], pitch, atol=1e-12)
    surge = np.array([b.sample(x)[0, 3] for x in t])
    assert np.allclose(surge, 0.3 * pitch, atol=1e-9 + 1e-6 * 0.3 * np.abs(pitch).max())


def test_shipped_profiles_are_found_from_any_working_directory(tmp_path, monkeypatch):
    """A profile name resolves outside the checkout too (the package's own profiles/ folder);
    it once looked in hil/profiles and found nothing there."""
    from hil.config.paths import profiles_dir
    from hil.profiles.loader import find_profile, profile_files

    monkeypatch.delenv("HIL_PROFILES", raising=False)
    monkeypatch.chdir(tmp_path)
    assert (profiles_dir() / "rigs" / "simulated.toml").is_file()
    assert len(profile_files()) >= 10
    assert find_profile("yaw-1hz").name == "yaw-1hz"

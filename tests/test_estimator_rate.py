"""estimator.rate_hz: sensing and the Kalman filter at a multiple of the 1 kHz loop (thesis 4.1.9:
its real-time model ran the filter at 5 kHz inside the 1 kHz controller).

The rig file refuses rates the rig cannot sample; the software plant reads each earlier sample
from its delayed history; the loop steps each axis's filter once per sample (pinned to the
filterpy reference at dt / 5); the loop model's lifted estimator is the fast system seen at the
tick; a 5 kHz run is reproducible and its log cannot be replayed (it holds one sample a tick).
"""

from __future__ import annotations

import re
import tomllib

import control
import numpy as np
import pytest
from click.testing import CliRunner

from drivers.simulated import SimulatedRig
from hil.cli.main import main
from hil.profiles.loader import find_profile
from hil.config.rigfile import LoadedRig, RigFile, load_rig, samples_per_tick
from hil.config.validation import ConfigError
from hil.control.loop_model import _lifted, estimator_ss
from hil.estimation.kalman import RateKalmanFilter
from hil.loop.fused_loop import FusedLoop
from hil.rig.interface import RawSample

from .conftest import PROFILES

SIM = PROFILES / "rigs" / "simulated.toml"


def rig_text(rate_hz=5000, substeps=10, accel_delay="0.0008", base=SIM):
    text = base.read_text()
    text = re.sub(r"^substeps_per_tick = \d+", f"substeps_per_tick = {substeps}", text, flags=re.M)
    text = re.sub(r"^accel_delay_s = \S+", f"accel_delay_s = {accel_delay}", text, flags=re.M)
    return re.sub(r"^(r_accel_dps2 = .*)$", rf"\1\nrate_hz = {rate_hz}", text, count=1, flags=re.M)


def five_khz(tmp_path, **kw) -> LoadedRig:
    path = tmp_path / "rig-5k.toml"
    path.write_text(rig_text(**kw))
    return load_rig(path)


@pytest.mark.parametrize(
    "kw, words",
    [
        (dict(rate_hz=3333), ["estimator.rate_hz = 3333", "1000.0 x 1..10"]),
        (dict(rate_hz=20000), ["estimator.rate_hz = 20000", "1..10"]),
        (dict(substeps=8, accel_delay="0.00075"), ["substeps_per_tick = 8", "multiple of 5"]),
    ],
)
def test_a_rate_the_rig_cannot_sample_is_refused_naming_the_field(tmp_path, kw, words):
    path = tmp_path / "bad.toml"
    path.write_text(rig_text(**kw))
    with pytest.raises(ConfigError) as err:
        load_rig(path)
    assert str(path) in str(err.value)
    for w in words:
        assert w in str(err.value)


def test_a_bench_rig_keeps_the_filter_at_the_loop_rate():
    """The serial card sends one gyro/encoder frame per tick (docs/serial-card-protocol.md)."""
    data = tomllib.loads((PROFILES / "rigs" / "bench.toml").read_text())
    data["estimator"]["rate_hz"] = 5000
    with pytest.raises(ValueError, match="serial gyro card sends one frame per tick"):
        RigFile.model_validate(data)


def test_the_default_is_the_loop_rate(sim_rig):
    assert sim_rig.spec.estimator.rate_hz is None and samples_per_tick(sim_rig.spec) == 1
    assert RawSample().sub_accel_v.shape == (0, 12)


def test_the_plant_reads_each_earlier_sample_from_its_delayed_history(tmp_path):
    """Every sample of a tick is the one the gyro would give at its own time: with the noise at
    a negligible level and the bearings held by friction (the body follows the base), the five
    readings of a 10 Hz yaw follow one smooth curve through the tick, 0.2 ms apart (a
    second-difference check: a sample from the wrong substep breaks the curve by ~1e-2 of its
    span, the sine's curvature alone gives ~1e-5)."""
    rig = five_khz(tmp_path)
    spec = rig.spec
    held = {"coulomb_friction_nm": 90.0, "stiction_nm": 90.0}
    spec = spec.model_copy(
        update={
            "plant": spec.plant.model_copy(update={"gyro_noise_var_dps2": 1e-30}),
            "axes": spec.axes.model_copy(update={"az": spec.axes.az.model_copy(update=held)}),
        }
    )
    sim = SimulatedRig(spec, find_profile("yaw-10hz").base_arrays(), seed=1)
    s = RawSample(5)
    sim.arm()
    rates = []
    for _ in range(60):
        sim.tick_source.wait()
        sim.read(s)
        sim.write(0.0, 0.0)
        rates.extend(list(s.sub_gyro_dps[:, 2]) + [s.gyro_dps[2]])
    w = np.array(rates[50:])  # past the start
    amp = np.ptp(w)
    assert amp > 1.0
    assert np.abs(np.diff(w, 2)).max() < 2e-3 * amp


def test_the_loop_steps_each_filter_once_per_sample(tmp_path):
    """The hot-path filters at dt / 5 against filterpy's KalmanFilter stepped on the same five
    measurements a tick (1e-9: both are the same arithmetic in float64)."""
    rig = five_khz(tmp_path)
    loop = FusedLoop(rig.spec, "standard")
    est = rig.spec.estimator
    ref = RateKalmanFilter(1e-3 / 5, est.q_jerk_deg, est.r_rate_dps2, est.r_accel_dps2)
    sim = SimulatedRig(rig.spec, find_profile("yaw-5hz").base_arrays(), seed=2)
    s = RawSample(loop.per_tick)
    row = np.zeros(200)
    sim.arm()
    for _ in range(300):
        sim.tick_source.wait()
        sim.read(s)
        sim.write(0.0, 0.0)
        loop.step(s, row)
        m = loop.sensing
        for k in range(4):  # the measurements the loop's kernels used, oldest first
            ref.step(m.earlier[k, 0], m.earlier[k, 1])
        ref.step(m.rate_az, m.accel_az)
        assert loop.kf_az.rate == pytest.approx(ref.rate, rel=1e-9, abs=1e-12)
        assert loop.kf_az.accel == pytest.approx(ref.accel, rel=1e-9, abs=1e-9)


def test_the_lifted_estimator_is_the_fast_system_seen_at_the_tick():
    """A random stable fast system with its input held over five steps, simulated step by step,
    against the lifted system's response at the tick (exact up to rounding)."""
    rng = np.random.default_rng(3)
    A = rng.standard_normal((4, 4))
    A *= 0.9 / max(abs(np.linalg.eigvals(A)))
    fast = control.ss(
        A, rng.standard_normal((4, 1)), rng.standard_normal((2, 4)), np.zeros((2, 1)), 2e-4
    )
    slow = _lifted(fast, 5, 1e-3)
    u = rng.standard_normal(40)
    x = np.zeros(4)
    ys = []
    for k in range(40):
        ys.append(np.asarray(fast.C) @ x)
        for _ in range(5):
            x = np.asarray(fast.A) @ x + np.asarray(fast.B)[:, 0] * u[k]
    resp = control.forced_response(slow, T=np.arange(40) * 1e-3, U=u)
    np.testing.assert_allclose(resp.outputs.T, np.array(ys), rtol=1e-9, atol=1e-12)
    assert slow.dt == 1e-3


def test_the_loop_model_moves_the_estimate_phase_a_little_at_5_khz(tmp_path):
    """Torque -> rate estimate at 40 Hz, the same plant and sensors: the filter rate moves the
    phase by ~0.12 deg (measured: the 5 kHz chain lags 0.124 deg more, although the filter alone,
    fed a consistent rate and acceleration, lags 0.12 deg less at 5 kHz). Bounds: not zero (the
    rate reaches the model) and well under the ~10 deg the elevation's margins miss by
    (docs/table-3.2.md)."""
    fast = five_khz(tmp_path)
    (tmp_path / "1k.toml").write_text(rig_text(rate_hz=1000))
    slow = load_rig(tmp_path / "1k.toml")
    w = np.array([2 * np.pi * 40.0])

    def phase(spec):
        resp = estimator_ss("el", spec)[0].frequency_response(w, squeeze=False).complex
        return float(np.angle(resp[0, 0, 0], deg=True))

    assert 0.03 < abs(phase(fast.spec) - phase(slow.spec)) < 0.5


def test_a_5_khz_run_is_reproducible_and_refuses_replay(tmp_path):
    rig = tmp_path / "rig-5k.toml"
    rig.write_text(rig_text())
    for i in range(2):
        log = tmp_path / f"run{i}.mcap"
        args = ["run", "--rig", str(rig), "--axis", "az", "--profile", "yaw-1hz"]
        args += ["--duration", "2", "--log", str(log), "--json"]
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 0, result.output
    from hil.record.mcap_read import read_run

    a, b = (read_run(tmp_path / f"run{i}.mcap")[0]["/hil/tick"] for i in range(2))
    assert len(a) == 2000 and a.tobytes() == b.tobytes()
    result = CliRunner().invoke(
        main,
        ["replay", str(tmp_path / "run0.mcap"), "--offline", "--out", str(tmp_path / "r.mcap")],
    )
    assert result.exit_code == 2
    assert "estimator.rate_hz = 5000" in result.output

"""The software plant behind the rig interface: lifecycle, raw signals, noise, delay, seeds."""

import math

import numpy as np
import pytest

from drivers.simulated import SimulatedRig
from hil.estimation.kinematics import AccelerometerArray
from hil.profiles.loader import at_rest, find_profile
from hil.rig.interface import RawSample, Rig, RigState, RigStateError, Status, TickSource
from hil.config.rigfile import LoadedRig
from hil.units import DEG


def make(sim_rig, profile="yaw-1hz", seed=1, **plant):
    spec = sim_rig.spec
    if plant:
        spec = spec.model_copy(update={"plant": spec.plant.model_copy(update=plant)})
    base = find_profile(profile).base_arrays() if profile else at_rest()
    return SimulatedRig(spec, base, seed)


def collect(rig, n, write=(0.0, 0.0)):
    s = RawSample()
    out = []
    for _ in range(n):
        rig.tick_source.wait()
        rig.read(s)
        rig.write(*write)
        out.append((s.t, s.accel_v.copy(), s.gyro_dps.copy(), s.encoder_counts.copy(), s.status))
    return out


def test_satisfies_the_rig_protocol(sim_rig):
    rig = make(sim_rig)
    assert isinstance(rig, Rig) and isinstance(rig.tick_source, TickSource)


def test_lifecycle_and_zero_output_outside_active(sim_rig):
    rig = make(sim_rig)
    assert rig.state is RigState.CONFIGURED
    with pytest.raises(RigStateError):
        rig.activate()
    rig.arm()
    assert rig.state is RigState.ARMED and rig.last_volts == (0.0, 0.0)
    rig.write(5.0, 5.0)
    assert rig.last_volts == (0.0, 0.0)  # armed: outputs stay at zero
    rig.activate()
    rig.write(12.0, -3.0)
    lsb = 20.0 / 2**16  # 16-bit DAC over +-10 V
    assert rig.last_volts == (10.0, round(-3.0 / lsb) * lsb)  # clipped, then quantized
    rig.safe()
    assert rig.state is RigState.SAFE and rig.last_volts == (0.0, 0.0)
    rig.write(5.0, 5.0)
    assert rig.last_volts == (0.0, 0.0)
    rig.close()
    assert rig.state is RigState.CLOSED


def test_same_seed_same_samples_other_seed_other_noise(sim_rig):
    runs = []
    for seed in (7, 7, 8):
        rig = make(sim_rig, seed=seed)
        rig.arm()
        rig.activate()
        runs.append(collect(rig, 200))
    a, b, c = runs
    assert all(np.array_equal(x[1], y[1]) and np.array_equal(x[2], y[2]) for x, y in zip(a, b))
    assert not np.array_equal(a[-1][2], c[-1][2])


def test_noise_levels_match_the_thesis_covariances(sim_rig):
    rig = make(sim_rig, profile=None)  # at rest: only noise (and gravity) in the signals
    rig.arm()
    samples = collect(rig, 20000)
    gyro = np.array([s[2] for s in samples])
    array = AccelerometerArray.from_spec(sim_rig.spec.accelerometers)
    scale = np.array([c.scale_v_per_mps2 for c in sim_rig.spec.accelerometers.channels])
    alpha = np.array([array.solve(s[1] / scale, np.zeros(3)) for s in samples]) / DEG
    # 20 000 samples: the variance estimate has relative std sqrt(2/N) = 1 %; 5 % is 5 sigma
    # (the array target includes the ADC quantization)
    assert np.var(gyro, axis=0) == pytest.approx([0.0054] * 3, rel=0.05)
    assert np.var(alpha, axis=0) == pytest.approx([58.25] * 3, rel=0.05)
    # gravity reads +1 g on the centre sensor's z channel, plus that channel's true offset
    mean_z = np.mean([s[1][2] for s in samples]) - rig._offset_v[2]
    assert mean_z / scale[2] == pytest.approx(9.80665, abs=2e-3)


def test_gyro_sees_the_base_motion_1p5_ms_late(sim_rig):
    rigid = sim_rig.spec.plant.azimuth.model_copy(update={"stiffness_nm_per_rad": 0.0})
    rig = make(
        sim_rig,
        profile="yaw-1hz",
        gyro_noise_var_dps2=0.0,
        gyro_bandwidth_hz=0.0,
        gyro_delay_s=0.0015,
        azimuth=rigid,
    )
    rig.arm()
    samples = collect(rig, 300)
    prof = find_profile("yaw-1hz")
    w = 2 * math.pi * prof.frequency_hz
    amp = 0.5 * prof.amplitude_pp_deg
    for t, _, gyro, _, _ in samples[5:]:
        # the gimbal is stuck to the base (no torque; carrying the inertia needs
        # J A w^2 = 0.131 N m < 0.14 N m stiction), so the z gyro reads the base yaw rate at
        # t - 1.5 ms (gyro bandwidth off, rigid azimuth); a 0.1 ms error would be ~0.02 deg/s
        assert gyro[2] == pytest.approx(amp * w * math.cos(w * (t - 0.0015)), rel=1e-9, abs=1e-12)


def test_encoders_count_the_relative_angle(sim_rig):
    rig = make(sim_rig, profile="yaw-1hz")
    rig.arm()
    rig.activate()
    s = RawSample()
    for _ in range(300):
        rig.tick_source.wait()
        rig.read(s)
        rig.write(5.0, 0.0)  # 4.65 N m drives the azimuth away from the base
    cpr = sim_rig.spec.axes.az.encoder_counts_per_rev
    assert s.encoder_counts[0] == math.floor(rig.plant.q[0] * cpr / (2 * math.pi))
    assert s.encoder_counts[0] > 1000


def test_unknown_rig_kind_has_no_driver(sim_rig):
    from hil.rig.factory import NoDriverError, build_rig

    other = LoadedRig(sim_rig.path, sim_rig.spec.model_copy(update={"kind": "hexapod"}), "")
    with pytest.raises(NoDriverError, match="no driver installed"):
        build_rig(other, at_rest(), 1)


def test_base_translation_reaches_the_accelerometers(sim_rig):
    from hil.plant.model import BaseMotionArrays

    pl = sim_rig.spec.plant
    centred = {"cog_m": [0.0, 0.0, 0.0]}
    spec = sim_rig.spec.model_copy(
        update={
            "plant": pl.model_copy(
                update={
                    "array_noise_var_dps2": 0.0,
                    "adc_bits": 0,
                    "accel_offset_std_v": 0.0,
                    "gravity_mps2": 0.0,
                    "accel_bandwidth_hz": 0.0,
                    "accel_delay_s": 0.0015,
                    "azimuth": pl.azimuth.model_copy(update=centred),
                    "elevation": pl.elevation.model_copy(update=centred),
                }
            )
        }
    )
    # surge 0.1 m amplitude at 2 Hz: with centred masses nothing turns, and every x channel
    # reads the base acceleration 1.5 ms late (a transport delay of 1.5 ms, no sensor lag)
    w = 2 * math.pi * 2.0
    rig = SimulatedRig(spec, BaseMotionArrays([(3, 0.1, w, 0.0)]), 1)
    rig.arm()
    samples = collect(rig, 400)
    scale = spec.accelerometers.channels[0].scale_v_per_mps2
    t, accel_v = samples[-1][0], samples[-1][1]
    expected = -0.1 * w * w * math.sin(w * (t - 0.0015))
    x_channels = [i for i, c in enumerate(spec.accelerometers.channels) if c.axis == "x"]
    assert accel_v[x_channels] / scale == pytest.approx([expected] * 4, rel=1e-9)
    assert rig.plant.q[2] == 0.0  # no unbalance, no rotation


def test_fault_toggles_stuck_noise_burst_delay_step(sim_rig):
    from hil.config.faults import Fault, FaultPlan

    plan = FaultPlan(
        faults=[
            Fault(kind="channel_stuck", channel=0, start_s=0.1, end_s=0.2),
            Fault(kind="noise_burst", signal="gyro", factor=100.0, start_s=0.3, end_s=0.4),
            Fault(kind="delay_step", delay_s=0.005, start_s=0.5),
        ]
    )
    rig = SimulatedRig(sim_rig.spec, find_profile("yaw-1hz").base_arrays(), 1, plan)
    clean = SimulatedRig(sim_rig.spec, find_profile("yaw-1hz").base_arrays(), 1)
    for r in (rig, clean):
        r.arm()
    a, b = collect(rig, 700), collect(clean, 700)
    stuck = [s[1][0] for s in a[100:200]]
    assert len(set(stuck)) == 1 and a[99][1][0] == b[99][1][0]
    gyro_a = np.array([s[2][0] for s in a[300:400]])
    gyro_b = np.array([s[2][0] for s in b[300:400]])
    assert np.std(gyro_a) > 30 * np.std(gyro_b)  # noise x100 on the gyro while the burst lasts
    # after the delay step the z gyro shows the base rate 5 ms later than the clean rig does
    za = np.array([s[2][2] for s in a[600:700]])
    zb = np.array([s[2][2] for s in b[595:695]])
    assert np.max(np.abs(za - zb)) < 0.5  # equal up to noise (0.07 deg/s per sample)


def test_a_fault_window_between_two_reads_fires_once(sim_rig):
    # on the wall clock a late tick is skipped, and its read with it: a one-off fault whose whole
    # window falls between two reads (here 1 ms inside ticks skipped at t = 0.100-0.102 s) must
    # still happen, once, on the next read, not silently never (the stall-limit test once passed
    # a 300 ms stall over this way)
    from hil.config.faults import Fault, FaultPlan

    plan = FaultPlan(
        faults=[
            Fault(kind="encoder_jump", axis="az", offset_deg=10.0, start_s=0.1005, end_s=0.1015)
        ]
    )
    rig = SimulatedRig(sim_rig.spec, at_rest(), 1, plan)
    clean = SimulatedRig(sim_rig.spec, at_rest(), 1)
    s, c = RawSample(), RawSample()
    jumps = []
    for r in (rig, clean):
        r.arm()
    for k in range(200):
        for r in (rig, clean):
            r.tick_source.wait()
        if 100 < k < 103:
            continue  # ticks 101 and 102 skipped: no read
        rig.read(s)
        clean.read(c)
        jumps.append(int(s.encoder_counts[0] - c.encoder_counts[0]))
    cpr = sim_rig.spec.axes.az.encoder_counts_per_rev
    step = int(round(10.0 / 360.0 * cpr))
    assert [j for j in jumps if j] == [step]  # once, on the read at tick 103
    assert jumps[101] == step


def test_a_clipped_command_is_flagged_on_the_next_sample(sim_rig):
    # the drive got less than asked: the log's status says so on the tick after the write
    rig = make(sim_rig)
    rig.arm()
    rig.activate()
    s = RawSample()
    flags = []
    for volts in (12.0, 1.0, -10.5, 0.0):
        rig.tick_source.wait()
        rig.read(s)
        rig.write(volts, 0.0)
        flags.append(bool(s.status & Status.OUTPUT_CLIPPED))
    rig.tick_source.wait()
    rig.read(s)
    flags.append(bool(s.status & Status.OUTPUT_CLIPPED))
    assert flags == [False, True, False, True, False]

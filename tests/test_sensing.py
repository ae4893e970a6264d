"""Calibration, zeroing, saturation validity and the frame transformation (issue 3)."""

import math

import numpy as np
import pytest

from drivers.simulated import SimulatedRig
from hil.record import layout as R
from hil.loop.fused_loop import FusedLoop
from hil.config.faults import Fault, FaultPlan
from hil.profiles.loader import at_rest, find_profile
from hil.rig.interface import RawSample, Status
from hil.loop.safety import SafetyMonitor
from hil.loop.scheduler import LoopFault, Scheduler, acquire_at_rest
from hil.estimation.sensing import InertialSensing, OffsetZeroing
from hil.units import DEG


def spec_with(sim_rig, **plant):
    spec = sim_rig.spec
    return spec.model_copy(update={"plant": spec.plant.model_copy(update=plant)}) if plant else spec


def test_saturated_channel_invalidates_the_affected_axes_in_the_same_tick(sim_rig):
    spec = sim_rig.spec
    channels = spec.accelerometers.channels
    p1y = next(i for i, c in enumerate(channels) if c.sensor == "P1" and c.axis == "y")
    plan = FaultPlan(
        faults=[Fault(kind="channel_saturated", channel=p1y, start_s=0.0095, end_s=0.0105)]
    )
    rig = SimulatedRig(spec, at_rest(), 1, plan)
    loop = FusedLoop(spec)
    rig.arm()
    rig.activate()
    s = RawSample()
    row = np.zeros(R.N_FIELDS)
    for tick in range(20):
        rig.tick_source.wait()
        rig.read(s)
        loop.step(s, row)
        rig.write(loop.volts_az, loop.volts_el)
        if tick == 10:
            # P1.y enters eq. 2.46 only: alpha_z (and so the azimuth) is invalid, x and y are not
            assert s.status & Status.ACCEL_SATURATED
            assert s.status & Status.ALPHA_Z_INVALID
            assert not s.status & (Status.ALPHA_X_INVALID | Status.ALPHA_Y_INVALID)
            assert not loop.sensing.accel_valid_az and loop.sensing.accel_valid_el
            assert int(row[R.STATUS]) == s.status  # and the log carries it
        else:
            assert loop.sensing.accel_valid_az and not s.status & Status.ACCEL_SATURATED


def test_zeroing_removes_offsets_at_rest(sim_rig):
    spec = sim_rig.spec
    rig = SimulatedRig(spec, at_rest(), 2)
    zero = OffsetZeroing(spec, 2000)
    rig.arm()
    acquire_at_rest(rig, 2000, zero.add)
    accel_v, gyro = zero.result()
    scale = np.array([c.scale_v_per_mps2 for c in spec.accelerometers.channels])
    gravity = np.array([9.80665 if c.axis == "z" else 0.0 for c in spec.accelerometers.channels])
    # at rest the channels read gravity plus this unit's true offsets plus noise: the mean over
    # 2000 samples is within 4 sigma/sqrt(N) = 1.5e-3 m/s^2 (plus ADC LSB/2 = 3.7e-3) of it;
    # gyro means within 4 * 0.0735/44.7 deg/s
    assert np.allclose(accel_v / scale, gravity + rig._offset_v / scale, atol=1.5e-3 + 3.8e-3)
    assert np.allclose(gyro, 0.0, atol=6.6e-3)
    sensing = InertialSensing(spec)
    sensing.set_offsets(accel_v, gyro)
    s = RawSample()
    rig.tick_source.wait()
    rig.read(s)
    sensing.update(s)
    assert abs(sensing.rate_az) < 5 * math.sqrt(0.0054) * DEG


def test_zeroing_is_refused_while_the_platform_moves(sim_rig):
    spec = sim_rig.spec
    rig = SimulatedRig(spec, find_profile("yaw-1hz").base_arrays(), 1)  # moving from t = 0
    loop = FusedLoop(spec)
    stream = R.RecordStream([])
    sched = Scheduler(rig, loop, stream, 100, SafetyMonitor(spec), OffsetZeroing(spec, 1000))
    with pytest.raises(LoopFault, match=r"zeroing refused: the rig is moving \(gyro z varies"):
        sched.run()
    assert rig.last_volts == (0.0, 0.0) and stream.rows_total == 0


def test_zeroing_succeeds_when_the_motion_starts_after_it(sim_rig):
    spec = sim_rig.spec
    rig = SimulatedRig(spec, find_profile("yaw-1hz").base_arrays().delayed(1.0), 1)
    sched = Scheduler(
        rig,
        FusedLoop(spec),
        R.RecordStream([]),
        100,
        SafetyMonitor(spec),
        OffsetZeroing(spec, 1000),
    )
    sched.run()
    assert sched.ticks_done == 100


def test_azimuth_rate_is_rotated_through_the_elevation_angle(sim_rig):
    spec = spec_with(
        sim_rig,
        initial_el_deg=30.0,
        gyro_noise_var_dps2=0.0,
        gyro_bandwidth_hz=0.0,
        array_noise_var_dps2=0.0,
        adc_bits=0,
        accel_offset_std_v=0.0,
        gyro_delay_s=0.0015,
        accel_delay_s=0.0015,
        accel_bandwidth_hz=0.0,
        gravity_mps2=0.0,
        azimuth=sim_rig.spec.plant.azimuth.model_copy(update={"stiffness_nm_per_rad": 0.0}),
        elevation=sim_rig.spec.plant.elevation.model_copy(update={"stiffness_nm_per_rad": 0.0}),
    )
    prof = find_profile("yaw-1hz")
    rig = SimulatedRig(spec, prof.base_arrays(), 1)
    sensing = InertialSensing(spec)
    rig.arm()
    s = RawSample()
    w = 2 * math.pi
    amp = 0.5 * prof.amplitude_pp_deg * DEG
    for _ in range(400):
        rig.tick_source.wait()
        rig.read(s)
        sensing.update(s)
    # both axes stuck (no torque): the azimuth body turns with the base yaw. With the elevation
    # at 30 deg the z gyro sees only cos(30) of it; rotated through the encoder angle, the loop's
    # azimuth rate is the whole base rate at t - 1.5 ms (encoder quantization 0.85 urad -> 1e-6).
    # Gravity is off: the elevation's 4 mm unbalance at 30 deg (0.067 N m) would exceed its
    # 0.011 N m stiction and let it fall with no controller running.
    t = s.t - 0.0015
    assert sensing.angle_el == pytest.approx(30 * DEG, abs=1e-6)
    expected_rate = amp * w * math.cos(w * t)
    assert sensing.rate_az == pytest.approx(expected_rate, rel=1e-6)
    assert s.gyro_dps[2] * DEG == pytest.approx(math.cos(30 * DEG) * expected_rate, rel=1e-6)
    assert sensing.accel_az == pytest.approx(-amp * w * w * math.sin(w * t), rel=1e-6, abs=1e-9)
    assert sensing.rate_el == pytest.approx(0.0, abs=1e-12)


_PROBE = """
import sys
import numpy as np
import hil
from hil.record import layout as R
from hil.rig.interface import RawSample
from hil.config.rigfile import load_rig
from hil.estimation.sensing import InertialSensing
assert hil.__file__.startswith(sys.argv[1]), hil.__file__
spec = load_rig(sys.argv[2]).spec
s = InertialSensing(spec)
x = RawSample()
x.encoder_counts[:] = [1000, 2000]
row = np.full(R.N_FIELDS, np.nan)
s.update(x, row)
print(row[R.INDEX["az_angle_encoder"]], row[R.INDEX["el_angle_encoder"]])
"""


def test_the_compiled_sensing_kernel_follows_a_changed_record_layout(tmp_path, sim_rig):
    # numba caches a kernel keyed on its own source file: a layout constant it read as a global
    # from hil.record.layout stayed baked in after layout.py changed (the elevation angle landed in
    # az_angle_encoder). A copy of the package, its cache warmed, then one field inserted.
    import os
    import shutil
    import subprocess
    import sys

    from tests.conftest import ROOT

    pkg = tmp_path / "src"
    shutil.copytree(ROOT / "hil", pkg / "hil", ignore=shutil.ignore_patterns("__pycache__"))
    env = dict(os.environ, PYTHONPATH=str(pkg))
    env.pop("NUMBA_CACHE_DIR", None)
    rig = str(ROOT / "profiles" / "rigs" / "simulated.toml")

    def probe():
        out = subprocess.run(
            [sys.executable, "-c", _PROBE, str(pkg), rig],
            env=env,
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert out.returncode == 0, out.stderr
        return [float(v) for v in out.stdout.split()]

    spec = sim_rig.spec
    expected = [
        1000 * 2 * math.pi / spec.axes.az.encoder_counts_per_rev,
        2000 * 2 * math.pi / spec.axes.el.encoder_counts_per_rev,
    ]
    assert probe() == pytest.approx(expected)  # and the kernel is now in the copy's cache
    assert list((pkg / "hil" / "estimation" / "__pycache__").glob("sensing._sense*.nbi"))
    records = pkg / "hil" / "record" / "layout.py"
    records.write_text(
        records.read_text().replace('RAW_FIELDS = ["t"]', 'RAW_FIELDS = ["t", "inserted"]', 1)
    )
    assert "inserted" in records.read_text()
    assert probe() == pytest.approx(expected)

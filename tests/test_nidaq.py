"""The NI-DAQmx adapter at the narrowest seam nidaqmx allows: its interpreter.

No NI driver or card exists here (``nidaqmx.Task()`` raises DaqNotFoundError), so these tests
replace what ``nidaqmx.utils._select_interpreter`` returns - the object every Task, stream
reader/writer and WatchdogTask call into for each DAQmx C function - with an autospec of
nidaqmx's own ``BaseInterpreter`` (as nidaqmx's unit tests do). Everything above it is the real
package: the calls below are exactly what the driver would make on a device. A test marked
``hardware`` runs the rig on a real device when HIL_NIDAQ_DEVICE names one.
"""

import os
from unittest import mock

import numpy as np
import pytest
import serial

import nidaqmx
from nidaqmx._base_interpreter import BaseInterpreter
from nidaqmx.constants import (
    AcquisitionType,
    Edge,
    FillMode,
    TerminalConfiguration,
    VoltageUnits,
    WatchdogAOExpirState,
    WDTTaskAction,
)
from nidaqmx.errors import DaqError, DaqWarning

from drivers.bench import BenchRig
from hil.rig.interface import RawSample, Status
from hil.config.rigfile import load_rig
from drivers.serial_frames import FrameEncoder, FrameFormat
from tests.conftest import PROFILES

BENCH = PROFILES / "rigs" / "bench.toml"


@pytest.fixture
def interpreter(monkeypatch):
    interp = mock.create_autospec(BaseInterpreter, instance=True)
    interp.create_task.side_effect = lambda name: (f"task:{name}", True)
    interp.get_task_attribute_string.return_value = "hil"
    interp.create_watchdog_timer_task_ex.return_value = ("task:wd", True)
    volts = np.arange(12) * 0.01

    def read(handle, n, timeout, fill, data):
        data[:] = volts
        return 1

    interp.read_analog_f64.side_effect = read
    interp.write_analog_f64.return_value = 1
    monkeypatch.setattr(nidaqmx.utils, "_select_interpreter", lambda *a, **k: interp)
    return interp


@pytest.fixture
def bench():
    spec = load_rig(BENCH).spec
    port = serial.serial_for_url("loop://", timeout=0)
    return BenchRig(spec, serial_port=port), port, spec


def calls_named(interp, name):
    return [c for c in interp.mock_calls if c[0] == name]


def test_arming_configures_the_channels_timing_outputs_and_watchdog(interpreter, bench):
    rig, _port, spec = bench
    rig.arm()
    ai = calls_named(interpreter, "create_ai_voltage_chan")
    assert [c.args for c in ai] == [
        (
            "task:hil-ai",
            f"Dev1/ai{i}",
            "",
            TerminalConfiguration.DIFF.value,
            -10.0,
            10.0,
            VoltageUnits.VOLTS.value,
            "",
        )
        for i in range(12)
    ]
    (timing,) = calls_named(interpreter, "cfg_samp_clk_timing")
    assert timing.args == (
        "task:hil-ai",
        1000.0,
        "",
        Edge.RISING.value,
        AcquisitionType.HW_TIMED_SINGLE_POINT.value,
        1000,
    )
    ao = calls_named(interpreter, "create_ao_voltage_chan")
    assert [c.args[:5] for c in ao] == [
        ("task:hil-ao", "Dev1/ao0", "", -10.0, 10.0),
        ("task:hil-ao", "Dev1/ao1", "", -10.0, 10.0),
    ]
    (wd,) = calls_named(interpreter, "create_watchdog_timer_task_ex")
    assert wd.args == ("Dev1", "hil-watchdog", 0.05)
    (expir,) = calls_named(interpreter, "cfg_watchdog_ao_expir_states")
    assert expir.args[1] == "Dev1/ao0:1"  # nidaqmx flattens the channel list
    assert expir.args[2].tolist() == [0.0, 0.0]
    assert expir.args[3].tolist() == [WatchdogAOExpirState.VOLTAGE.value] * 2
    # 0 V is written before the input clock starts
    names = [c[0] for c in interpreter.mock_calls]
    first_write = names.index("write_analog_f64")
    assert interpreter.mock_calls[first_write].args[5].tolist() == [0.0, 0.0]
    starts = [
        i
        for i, c in enumerate(interpreter.mock_calls)
        if c[0] == "start_task" and c.args == ("task:hil-ai",)
    ]
    assert starts and first_write < starts[0]
    rig.close()


def test_each_tick_reads_one_sample_and_writes_one_sample(interpreter, bench):
    rig, port, spec = bench
    rig.arm()
    rig.activate()
    port.write(FrameEncoder(FrameFormat()).encode(0, (0.5, 0.0, -0.5), (100, 200)))
    sample = RawSample()
    rig.tick_source.wait()
    rig.read(sample)
    rig.write(1.25, -0.5)
    (read,) = calls_named(interpreter, "read_analog_f64")
    assert read.args[:4] == ("task:hil-ai", 1, 0.1, FillMode.GROUP_BY_CHANNEL.value)
    assert sample.accel_v.tolist() == pytest.approx((np.arange(12) * 0.01).tolist())
    assert sample.gyro_dps.tolist() == pytest.approx([0.5, 0.0, -0.5])
    assert sample.encoder_counts.tolist() == [100, 200]
    last = calls_named(interpreter, "write_analog_f64")[-1]
    assert last.args[:5] == ("task:hil-ao", 1, True, 0.1, FillMode.GROUP_BY_CHANNEL.value)
    assert last.args[5].tolist() == [1.25, -0.5]
    resets = calls_named(interpreter, "control_watchdog_task")
    assert resets[-1].args == ("task:wd", WDTTaskAction.RESET_TIMER.value)
    rig.close()


def test_a_clipped_command_is_written_at_the_limit_and_flagged(interpreter, bench):
    rig, port, spec = bench
    rig.arm()
    rig.activate()
    frame = FrameEncoder(FrameFormat()).encode(0, (0.0, 0.0, 0.0), (0, 0))
    sample = RawSample()
    statuses = []
    for volts in (25.0, 1.0):  # over the +-10 V output limit, then within it
        port.write(frame)
        rig.tick_source.wait()
        rig.read(sample)
        statuses.append(sample.status & Status.OUTPUT_CLIPPED)
        rig.write(volts, 0.0)
        written = calls_named(interpreter, "write_analog_f64")[-1].args[5].tolist()
        assert written[0] == min(volts, spec.axes.az.output_limit_v)
    port.write(frame)
    rig.tick_source.wait()
    rig.read(sample)
    statuses.append(sample.status & Status.OUTPUT_CLIPPED)
    assert [bool(x) for x in statuses] == [False, True, False]
    rig.close()


def test_stop_writes_zero_before_stopping_and_clearing(interpreter, bench):
    rig, _port, _spec = bench
    rig.arm()
    rig.activate()
    rig.write(3.0, 2.0)
    rig.close()
    names = [c[0] for c in interpreter.mock_calls]
    last_write = max(i for i, n in enumerate(names) if n == "write_analog_f64")
    assert interpreter.mock_calls[last_write].args[5].tolist() == [0.0, 0.0]
    stops = [i for i, n in enumerate(names) if n in ("stop_task", "clear_task")]
    assert stops and min(stops) > last_write
    assert {c.args[0] for c in calls_named(interpreter, "clear_task")} == {
        "task:hil-ai",
        "task:hil-ao",
        "task:wd",
    }
    assert rig.last_volts == (0.0, 0.0)


def test_safe_writes_zero_at_once(interpreter, bench):
    rig, _port, _spec = bench
    rig.arm()
    rig.activate()
    rig.write(3.0, 2.0)
    rig.safe()
    assert calls_named(interpreter, "write_analog_f64")[-1].args[5].tolist() == [0.0, 0.0]
    rig.write(4.0, 4.0)  # not active any more: zero is written whatever is asked
    assert calls_named(interpreter, "write_analog_f64")[-1].args[5].tolist() == [0.0, 0.0]
    rig.close()


def test_a_late_read_is_flagged_not_fatal(interpreter, bench):
    rig, _port, _spec = bench

    def late(handle, n, timeout, fill, data):
        data[:] = 1.0
        import warnings

        warnings.warn(
            DaqWarning("Read did not complete before the arrival of the next sample clock", 209800),
            stacklevel=2,
        )
        return 1

    rig.arm()
    interpreter.read_analog_f64.side_effect = late
    rig.tick_source.wait()
    s = RawSample()
    rig.read(s)
    assert s.status & Status.ACQUISITION_LATE and s.accel_v[0] == 1.0
    assert rig.diagnostics()["late_reads"] == 1
    rig.close()


def test_a_device_without_a_watchdog_gets_a_warning(interpreter, bench):
    interpreter.create_watchdog_timer_task_ex.side_effect = DaqError(
        "watchdog not supported", -200452
    )
    rig, _port, _spec = bench
    rig.arm()
    assert any("no hardware watchdog" in w for w in rig.diagnostics()["warnings"])
    rig.close()


def test_without_the_ni_driver_the_error_is_clear():
    spec = load_rig(BENCH).spec
    rig = BenchRig(spec, serial_port=serial.serial_for_url("loop://", timeout=0))
    with pytest.raises(nidaqmx.errors.Error):
        rig.arm()
    rig.close()


@pytest.mark.hardware
@pytest.mark.skipif(
    not os.environ.get("HIL_NIDAQ_DEVICE"),
    reason="needs a real NI device: set HIL_NIDAQ_DEVICE (and HIL_SERIAL_PORT)",
)
def test_on_real_hardware(tmp_path):  # pragma: no cover - not on CI
    from hil.profiles.loader import find_profile
    from hil.loop.run import RunRequest, run_test

    rig = load_rig(BENCH)
    dev, port = os.environ["HIL_NIDAQ_DEVICE"], os.environ.get("HIL_SERIAL_PORT", "/dev/ttyS0")
    text = rig.text.replace("Dev1", dev).replace('"/dev/ttyS0"', f'"{port}"')
    path = tmp_path / "bench.toml"
    path.write_text(text)
    res = run_test(
        RunRequest(
            rig=load_rig(path),
            profile=find_profile("yaw-1hz"),
            axis="az",
            duration_s=2.0,
            log_path=tmp_path / "hw.mcap",
            allow_envelope=True,
        )
    )
    assert res.ticks == 2000

"""Safe state: each fault the safety monitor knows, injected through the software plant's fault toggles,
stops the loop within the tick with its reason in the log; SIGTERM stops a run the same way."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from hil.cli.main import main
from hil.record.mcap_read import read_run
from tests.conftest import (
    HIL,
    PROFILES,
    ROOT,
    hil_argv,
    invoke_hil,
    start_realtime_run,
    wall_clock_rig,
    wall_clock_rig_text,
)

SIM = PROFILES / "rigs" / "simulated.toml"
BENCH_SIM = PROFILES / "rigs" / "bench-sim.toml"


STALL_300_MS = 'kind = "compute_stall"\nstall_s = 0.3\nstart_s = 1.0\nend_s = 1.001\n'
"""One tick's read at 1.0 s takes 0.3 s."""


def wall_clock_run(tmp_path, fault: str, seconds: int, rig=SIM):
    """A run paced by the wall clock (without SCHED_FIFO) under the fault plan ``fault``."""
    return run_with(tmp_path, fault, rig, ("--realtime", "--no-fifo"), str(seconds))


def run_with(tmp_path, fault: str, rig=SIM, extra=(), duration="4"):
    plan = tmp_path / "plan.toml"
    plan.write_text("[[faults]]\n" + fault)
    log = tmp_path / "f.mcap"
    argv = hil_argv("run --rig", rig, "--axis az --profile yaw-1hz --duration", duration)
    res = CliRunner().invoke(main, argv + hil_argv("--json --log", log, "--faults", plan, *extra))
    return res, log


def tripped(res, log, words, at_s=None):
    assert res.exit_code == 3, res.output  # EXIT_FAULT: stopped on a fault, outputs at zero
    assert words in res.output  # the one-line reason is printed
    topics, meta = read_run(log)  # the log is finished and readable
    assert words in meta["result"]["fault"]
    assert json.loads(meta["rig"]["outputs_at_stop_v"]) == [0.0, 0.0]
    ticks = topics["/hil/tick"]
    t = ticks["t"] - ticks["t"][0]
    if at_s is not None:
        # the tick that tripped is the last one logged, with nothing written to the drives
        assert t[-1] == pytest.approx(at_s, abs=1.5e-3)
        assert ticks["az_command_v"][-1] == 0.0 and ticks["el_command_v"][-1] == 0.0
    return ticks


def test_stale_sensor_data(tmp_path):
    res, log = run_with(tmp_path, 'kind = "gyro_frame_loss"\nstart_s = 2.0\n')
    # the 5th tick in a row without a fresh frame (safety.max_stale_ticks = 5)
    tripped(res, log, "no fresh gyro/encoder frame for 5 ticks", at_s=2.004)


def test_crc_error_burst(tmp_path):
    # stale frames would trip first (5 in a row); with that limit relaxed the CRC limit acts
    rig = tmp_path / "rig.toml"
    rig.write_text(BENCH_SIM.read_text() + "\n[safety]\nmax_stale_ticks = 1000\n")
    res, log = run_with(
        tmp_path, 'kind = "card_corruption"\nfraction = 0.05\nstart_s = 2.0\n', rig=rig
    )
    # 5 % of bytes loses 41 % of the frames even with single-bit correction: more than 100
    # lost-frame ticks (safety.max_frame_errors) about 0.25 s after 2 s
    ticks = tripped(res, log, "serial CRC errors")
    t = ticks["t"] - ticks["t"][0]
    assert 2.0 < t[-1] < 2.6


def test_nan_in_the_loop(tmp_path):
    res, log = run_with(tmp_path, 'kind = "nan_value"\nchannel = 2\nstart_s = 2.0\n')
    tripped(res, log, "NaN or infinity", at_s=2.0)


def test_over_angle(tmp_path):
    res, log = run_with(
        tmp_path, 'kind = "encoder_jump"\naxis = "el"\noffset_deg = 75\nstart_s = 2.0\n'
    )
    tripped(res, log, "el over-angle", at_s=2.0)


def test_over_speed(tmp_path):
    res, log = run_with(
        tmp_path, 'kind = "encoder_jump"\naxis = "az"\noffset_deg = 5\nstart_s = 2.0\n'
    )
    tripped(res, log, "az over-speed", at_s=2.0)


def test_torque_at_the_limit_too_long(tmp_path):
    # 9.5 N m against the azimuth's 9.3 N m: the command saturates and stays there
    res, log = run_with(
        tmp_path, 'kind = "disturbance_torque"\naxis = "az"\ntorque_nm = 9.5\nstart_s = 2.0\n'
    )
    ticks = tripped(res, log, "az torque at its limit")
    t = ticks["t"] - ticks["t"][0]
    assert 2.5 < t[-1] < 2.6  # 0.5 s at the limit (safety.max_torque_at_limit_s) after it began


def test_driver_exception(tmp_path):
    res, log = run_with(tmp_path, 'kind = "driver_exception"\nstart_s = 2.0\n')
    ticks = tripped(res, log, "OSError: simulated driver failure")
    t = ticks["t"] - ticks["t"][0]
    assert t[-1] == pytest.approx(1.999, abs=1.5e-3)  # the read of 2.0 s raised


@pytest.mark.realtime
def test_repeated_overruns_on_the_wall_clock(tmp_path):
    every_tick_late = 'kind = "compute_stall"\nstall_s = 0.0015\nstart_s = 1.0\n'
    # the wall-clock tests' 250 ms stall limit: the default 20 ms trips first on a loaded host's
    # own stalls (23 and 44.6 ms seen in CI), which is not what this test is about
    res, log = wall_clock_run(tmp_path, every_tick_late, 3, rig=wall_clock_rig(tmp_path))
    ticks = tripped(res, log, "20 consecutive overruns")
    t = ticks["t"] - ticks["t"][0]
    assert 1.0 < t[-1] < 1.2


def test_accelerometer_saturation_degrades_instead_of_stopping(tmp_path):
    # P1.y (channel 4) feeds alpha_z, the azimuth's acceleration (the degraded mode)
    res, log = run_with(
        tmp_path,
        'kind = "channel_saturated"\nchannel = 4\nstart_s = 2.0\nend_s = 2.5\n',
        extra=("--controller", "sdf-lqr"),
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["fault"] is None and any("fallback to standard" in e for e in out["events"])


def test_sigterm_stops_a_run_safely(tmp_path):
    log = tmp_path / "term.mcap"
    # signal once the log holds its first flushed chunk (256 KB, ~0.6 s of ticks)
    proc = start_realtime_run(
        log, 300_000, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 3, err
    assert "stopped by the operator (SIGTERM)" in err
    topics, meta = read_run(log)  # complete, with its summary
    assert "stopped by the operator" in meta["result"]["fault"]
    assert json.loads(meta["rig"]["outputs_at_stop_v"]) == [0.0, 0.0]
    assert len(topics["/hil/tick"]) > 100


@pytest.mark.realtime
def test_kill_9_then_salvage_keeps_every_tick_up_to_a_second_before(tmp_path):
    import os

    from hil.record.salvage import salvage

    log = tmp_path / "k.mcap"
    partial = tmp_path / "k.mcap.partial"
    semaphores = set(os.listdir("/dev/shm"))
    # until the run has logged a second or two
    proc = start_realtime_run(
        log,
        600_000,
        120,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGKILL)  # the run and its recorder process, no clean-up at all
    killed_unix = time.time()
    proc.wait()
    # multiprocessing's tracker died in the same kill, so the recorder's queue semaphores stay
    # in /dev/shm: what a kill -9 of a whole process group costs, removed here, not in the test
    for name in set(os.listdir("/dev/shm")) - semaphores:
        if name.startswith("sem.mp-"):
            os.unlink(f"/dev/shm/{name}")
    assert partial.exists() and not log.exists()
    r = salvage(partial)
    topics, meta = read_run(r["output"])  # the official reader accepts it
    ticks = topics["/hil/tick"]
    assert len(ticks) == r["ticks"] > 1000 and "salvage" in meta and "run" in meta
    assert r["messages"] == len(ticks) + len(topics["/hil/timing"])
    t = ticks["t"]
    steps = t[1:] - t[:-1]
    # contiguous: every step a whole tick, and no hole a lost chunk would leave (~0.6 s). On a
    # loaded machine the wall clock skips ticks (a late deadline is dropped, not run late: 2.1 %
    # of steps in one CI run under load), each hole bounded by the stall limit that would have
    # stopped the run (WALL_CLOCK_SAFETY: 250 ms), 2.4x short of a lost chunk
    ticks_per_step = steps / 1e-3
    assert np.all(abs(ticks_per_step - np.round(ticks_per_step)) < 1e-6)
    assert steps.min() > 0.5e-3 and steps.max() <= 0.251, steps.max()
    # most steps are one tick: 83 % in one CI run on a slow host (17 % of deadlines dropped);
    # the failures this tells apart are a log of every other tick (0 %) and the lost chunk above
    assert (abs(steps - 1e-3) < 1e-9).mean() > 0.5
    # the log says when tick 0 was (metadata `clock`); on the wall clock tick time runs with
    # real time, so the kill came at tick time killed_unix - tick0: every tick up to at most
    # 1 s before it is in the salvaged log (what is lost: the chunk being filled, ~0.63 s, and
    # the ring's backlog); 20 ms for arming-to-tick-0 and the time stamps
    t_kill = killed_unix - float(meta["clock"]["tick0_unix_s"])
    assert t_kill - t[-1] <= 1.0 + 0.02, (t_kill, t[-1])


def test_a_full_log_disk_stops_the_run_with_that_reason(tmp_path):
    # the log's partial file is /dev/full: every write fails with ENOSPC, as on a full disk
    log = tmp_path / "full.mcap"
    (tmp_path / "full.mcap.partial").symlink_to("/dev/full")
    res = subprocess.run(
        HIL
        + hil_argv(
            "run --rig",
            wall_clock_rig(tmp_path),
            "--axis az --profile yaw-1hz --duration 5 --realtime --no-fifo --log",
            log,
        ),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode != 0
    assert "disk is full" in res.stderr  # before arming, or mid-run through the safe path


@pytest.mark.parametrize(
    "code, words",
    [(1.0, "abort requested"), (2.0, "disk is full"), (3.0, "recorder process failed")],
)
def test_the_recorder_cell_stops_the_loop_at_the_next_check(sim_rig, code, words):
    import numpy as np

    from hil.record import layout as R
    from hil.rig.interface import RawSample
    from hil.loop.safety import SafetyMonitor

    cell = np.zeros(1)
    mon = SafetyMonitor(sim_rig.spec, cell)
    row = np.zeros(R.N_FIELDS)
    assert mon.check(RawSample(), row) is None
    cell[0] = code  # what the recorder process writes into the shared ring's header
    assert words in mon.check(RawSample(), row)


@pytest.mark.realtime
def test_a_frozen_subscriber_neither_stalls_the_loop_nor_loses_ticks(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rig = tmp_path / "rig.toml"
    # the failure guarded against is a loop blocked by the frozen subscriber for seconds (its 5 s
    # freeze): the wall-clock tests' 250 ms stall limit catches it, where the default 20 ms also
    # trips on this shared VM's own host stalls (23 and 44.6 ms seen in CI)
    rig.write_text(
        wall_clock_rig_text(
            f'\n[telemetry]\nenabled = true\nrig_id = "frz"\nlisten = "tcp/127.0.0.1:{port}"\n'
        )
    )
    sub = subprocess.Popen(
        [
            sys.executable,
            "-c",
            (
                "import time, zenoh\n"
                "from hil.record.telemetry import session_config\n"
                f"s = zenoh.open(session_config(connect='tcp/127.0.0.1:{port}'))\n"
                "s.declare_subscriber('hil/frz/**', lambda x: None)\n"
                "time.sleep(120)\n"
            ),
        ],
        cwd=ROOT,
    )
    log = tmp_path / "frz.mcap"
    run = subprocess.Popen(
        HIL
        + hil_argv(
            "run --rig",
            rig,
            "--axis az --profile yaw-1hz --duration 9 --realtime --no-fifo --json --log",
            log,
        ),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(4.0)
        sub.send_signal(signal.SIGSTOP)  # a console frozen for 5 s while the rig publishes
        time.sleep(5.0)
        sub.send_signal(signal.SIGCONT)
        out, err = run.communicate(timeout=120)
    finally:
        sub.kill()
        sub.wait()
    assert run.returncode == 0, err
    result = json.loads(out)
    topics, meta = read_run(log)
    assert meta["recorder"]["dropped_rows"] == "0"
    # every tick is in the log (a tick the wall clock skipped is not a tick)
    assert len(topics["/hil/tick"]) == 9000 - result["timing"]["skipped_ticks"]
    # congestion control DROP: the loop never waited for the frozen subscriber. A loop that
    # waited through the 5 s would show one tick ~5 s late and at least the 5000 ticks of the
    # freeze skipped, of 9000; no tick anywhere near that late, and fewer skips than the freeze
    # alone would cost. (A loop that never waited, without SCHED_FIFO beside two CPU hogs on
    # these 2 cores, skipped 2858-2886 ticks and overran 5313 per 10^4: as many overruns as the
    # failure's ~5500, so they are no measure of it; 4500 skips sits between the two.)
    assert result["timing"]["lateness_max_us"] < 100_000
    assert result["timing"]["skipped_ticks"] < 4500


def test_a_loop_fault_crosses_a_process_boundary():
    import pickle

    from hil.loop.scheduler import LoopFault

    back = pickle.loads(pickle.dumps(LoopFault("over-speed on az", 1234)))
    assert (back.reason, back.tick) == ("over-speed on az", 1234)
    assert str(back) == "run stopped at tick 1234: over-speed on az"


@pytest.mark.realtime
def test_one_long_stall_stops_a_wall_clock_run(tmp_path):
    # one tick's read takes 0.3 s (a stall under CPU load measured 272 ms): not a run of
    # consecutive overruns, but the drives held a stale command for 300 ms
    # the limit at 150 ms (the default 20 ms trips on a host stall of a loaded machine first:
    # at 0.68 s with two CPU hogs on these 2 cores), still half the injected stall
    rig = tmp_path / "rig.toml"
    rig.write_text(SIM.read_text() + "\n[safety]\nmax_stall_ms = 150\n")
    res, log = wall_clock_run(tmp_path, STALL_300_MS, 3, rig=rig)
    ticks = tripped(res, log, "the loop stalled")
    assert "safety.max_stall_ms = 150" in res.output
    t = ticks["t"] - ticks["t"][0]
    # stopped at the stalled tick (1 s of loop time), not at the end of the run (3 s); t counts
    # from the first logged tick, which a loaded host can deliver a few ticks late (0.998 s
    # measured), so the bound is the failure's distance, not a tick's
    assert 0.9 <= t[-1] < 1.5


@pytest.mark.realtime
def test_the_stall_limit_is_the_rig_files(tmp_path):
    # a limit above the stall: the run goes on (the limit is data, not a constant)
    rig = tmp_path / "rig.toml"
    rig.write_text(SIM.read_text() + "\n[safety]\nmax_stall_ms = 2000\n")
    res, _log = wall_clock_run(tmp_path, STALL_300_MS, 2, rig=rig)
    assert res.exit_code == 0, res.output
    # the stall did happen (a test that passed because the stall never came would prove nothing)
    assert json.loads(res.output)["timing"]["compute_max_us"] >= 290e3


@pytest.mark.parametrize(
    "table, field, value",
    [
        ("safety", "max_angle_deg", "[nan, nan]"),
        ("safety", "max_rate_dps", "inf"),
        ("safety", "max_stall_ms", "nan"),
        ("controllers.standard.az", "kp", "nan"),
        ("plant", "gyro_noise_var_dps2", "inf"),
        ("zeroing", "max_rate_dps", "-inf"),
    ],
)
def test_nan_and_infinity_are_refused_in_every_limit_and_gain(tmp_path, table, field, value):
    import tomllib

    import tomlkit

    doc = tomlkit.parse(SIM.read_text())
    node = doc
    for part in table.split("."):
        node = node.setdefault(part, tomlkit.table())
    node[field] = tomllib.loads(f"x = {value}")["x"]
    rig = tmp_path / "rig.toml"
    rig.write_text(tomlkit.dumps(doc))
    res = CliRunner().invoke(main, ["check", str(rig)])
    assert res.exit_code == 2 and f"{table}.{field}" in res.output, res.output
    assert "finite" in res.output


@pytest.mark.parametrize(
    "kind, text",
    [
        (
            "profile",
            'name = "p"\nkind = "sinusoid"\nmotion = "yaw"\nfrequency_hz = nan\n'
            "amplitude_pp_deg = 0.5\n",
        ),
        (
            "profile",
            'name = "p"\nkind = "sines"\n[[components]]\nmotion = "yaw"\n'
            "frequency_hz = 1.0\namplitude_pp = inf\n",
        ),
        ("faults", '[[faults]]\nkind = "encoder_jump"\naxis = "az"\noffset_deg = nan\n'),
        (
            "campaign",
            'name = "p"\nduration_s = nan\n[[group]]\naxes = ["az"]\n'
            'controllers = ["standard"]\nprofiles = ["yaw-1hz"]\n',
        ),
    ],
)
def test_nan_is_refused_in_profiles_faults_and_campaigns(tmp_path, kind, text):
    f = tmp_path / "p.toml"
    f.write_text(text)
    res = CliRunner().invoke(main, ["check", str(f)])
    assert res.exit_code == 2 and "finite" in res.output, res.output


def test_identification_runs_under_the_safety_monitor(tmp_path):
    # the sweep drives the azimuth open loop; with a tight angle limit it must trip, safely
    rig = tmp_path / "rig.toml"
    rig.write_text(SIM.read_text() + "\n[safety.identification]\nmax_angle_deg = [0.001, 60.0]\n")
    res = invoke_hil(
        "identify sweep --rig", rig, "--axis az --points 10 --plot", tmp_path / "s.png"
    )
    assert res.exit_code == 3, res.output
    assert "az over-angle" in res.output and "safety.max_angle_deg = 0.001" in res.output
    assert "Traceback" not in res.output


def test_a_scheduler_cannot_be_built_without_a_safety_monitor(sim_rig):
    from drivers.simulated import SimulatedRig
    from hil.record import layout as R
    from hil.loop.fused_loop import FusedLoop
    from hil.profiles.loader import at_rest
    from hil.loop.scheduler import Scheduler

    rig = SimulatedRig(sim_rig.spec, at_rest(), 1)
    with pytest.raises(TypeError, match="SafetyMonitor"):
        Scheduler(rig, FusedLoop(sim_rig.spec), R.RecordStream([]), 10, None)


@pytest.mark.realtime
def test_the_first_paced_ticks_run_warm_code(tmp_path):
    # every kernel on the tick's path is loaded before arming: before the fix the first tick
    # computed 9-23 ms (safety's kernel loading) and skipped 8-22 ticks. Bound: 5 ms, a
    # quarter of the cold cost and far above a warm tick (~0.1 ms) plus this VM's stalls. Run
    # as runs go, with SCHED_FIFO (falls back with a warning where refused): without it a host
    # stall of 1-2 ms skipped a tick in the first 100 in 1 of 8 runs, before and after this
    # test's fix alike, which is not the cold-code failure it guards against
    log = tmp_path / "warm.mcap"
    rig = wall_clock_rig(tmp_path)  # a stall trip is not the failure guarded against
    res = invoke_hil(
        "run --rig", rig, "--axis az --profile yaw-1hz --duration 2 --realtime --log", log
    )
    assert res.exit_code == 0, res.output
    topics = read_run(log)[0]
    first = topics["/hil/timing"]["compute_us"][:100]
    assert first[0] < 5000 and first.max() < 5000, first[:5]
    # the ticks the first ticks' own compute time made the clock skip (a tick of c ms skips
    # floor(c) ticks): the cold-code failure skipped 8-22 so. The clock's skips themselves are
    # no measure of it: a loaded host skips ticks with warm code (49 in the first 100 with two
    # CPU hogs on these 2 cores, each first tick computing < 5 ms). Bound 5, between what a
    # slow host's stalls add with warm code (0-2 in five runs here, 3 in one CI run: ticks of
    # 1-2.5 ms scattered through the first 100, not at their start) and the failure's 8-22
    caused = int(np.sum(np.floor(first / 1000.0)))
    assert caused <= 5, caused


def test_the_scheduler_takes_its_limits_from_the_rig_file_identification_too(tmp_path):
    """No defaults of its own: a run and an identification procedure both stop at the rig
    file's loop.max_consecutive_overruns and safety.max_stall_ms (identification's Scheduler
    used to keep 5 and 20 ms whatever the file said)."""
    from hil.config.rigfile import load_rig
    from hil.identify import procedures
    from hil.loop import scheduler as sch

    rig = tmp_path / "rig.toml"
    rig.write_text(
        SIM.read_text().replace("[loop]\n", "[loop]\nmax_consecutive_overruns = 77\n", 1)
        + "\n[safety]\nmax_stall_ms = 123\n"
    )
    loaded = load_rig(rig)
    seen = []
    real = sch.Scheduler.run

    def spy(self):
        seen.append((self.max_overruns, self.max_stall_ns))
        return real(self)

    sch.Scheduler.run = spy
    try:
        procedures.identify_friction(loaded, "az")
    finally:
        sch.Scheduler.run = real
    assert seen == [(77, 123_000_000)]

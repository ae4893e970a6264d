"""Stop requests: a signal at any moment of a run, from process start to its end, stops it
safely (exit 3, outputs at zero, log finished, its last row the zeroing write) or, before the
rig was armed, arms nothing (exit 130) - never swallowed, never a traceback."""

import random
import signal
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from hil.record import layout as R
from hil.rig import stop as hil_stop
from hil.loop.fused_loop import FusedLoop
from hil.record.mcap_read import read_run
from hil.profiles.loader import find_profile
from hil.rig.interface import Status
from hil.loop.run import RunRequest, run_test
from hil.loop.safety import SafetyMonitor
from hil.loop.scheduler import LoopFault, Scheduler
from hil.rig.stop import StopRequested
from tests.conftest import HIL, hil_argv, ROOT

SAFE = int(Status.SAFE_STATE)
CMD = [R.INDEX["az_command_v"], R.INDEX["el_command_v"]]
# a run whose loop takes well over a second of wall time: a swallowed signal shows as a
# process that went on for the rest of its run after the signal (the bug: exit 0 ~1-2 s later)
DURATION_S = "60"
SWALLOWED_S = 1.0


def _command(log):
    return HIL + hil_argv("run --axis az --profile yaw-1hz --duration", DURATION_S, "--log", log)


def _handlers_installed(pid: int) -> bool:
    """Whether the process catches SIGHUP: only hil.rig.stop's handler does (Python itself catches
    SIGINT from its first moments), so this tells whether our code is running yet."""
    try:
        status = open(f"/proc/{pid}/status").read()
    except OSError:
        return False
    mask = next(
        int(line.split()[1], 16) for line in status.splitlines() if line.startswith("SigCgt:")
    )
    return bool(mask & (1 << (signal.SIGHUP - 1)))


def _run_signalled(args):
    log, offset, signum = args
    proc = subprocess.Popen(
        _command(log), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    t0 = time.monotonic()
    time.sleep(offset)
    sent = None
    ours = _handlers_installed(proc.pid)
    if proc.poll() is None:
        try:
            proc.send_signal(signum)
            sent = time.monotonic()
        except ProcessLookupError:
            pass
    out, err = proc.communicate(timeout=120)
    return {
        "log": log,
        "offset": offset,
        "signum": signum,
        "sent": sent,
        "ours": ours,
        "after_signal_s": time.monotonic() - sent if sent else None,
        "rc": proc.returncode,
        "out": out,
        "err": err,
        "wall": time.monotonic() - t0,
    }


def test_a_signal_at_any_moment_stops_safely_or_arms_nothing(tmp_path):
    t0 = time.monotonic()
    ref = subprocess.run(
        _command(tmp_path / "ref.mcap"), cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert ref.returncode == 0, ref.stderr
    total = time.monotonic() - t0
    rng = random.Random(13)
    # half the signals in the first 0.8 s (the start-up before arming: imports, the rig, the
    # warm pass; ~0.5 s since issue 17 made it short, so offsets over the whole run alone left
    # too few there), half from then to the run's end
    jobs = [
        (
            tmp_path / f"s{i}.mcap",
            rng.uniform(0.0, 0.8) if i % 2 else rng.uniform(0.8, max(0.9, total * 1.05)),
            (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)[i % 3],
        )
        for i in range(30)
    ]
    with ThreadPoolExecutor(2) as pool:
        results = list(pool.map(_run_signalled, jobs))
    outcomes = {0: 0, 3: 0, 130: 0, "default action": 0, "interpreter start-up": 0}
    for r in results:
        where = f"offset {r['offset']:.3f} s, {signal.Signals(r['signum']).name}: {r['err']}"
        if not r["ours"] and not r["log"].exists():
            # sent before the interpreter reached the first line of hil (its own start-up,
            # ~20 ms): Python's or the OS's default action, with nothing of ours started
            assert r["offset"] < 0.5 and r["out"] == "", where
            assert r["rc"] in (-r["signum"], 1), where
            outcomes["interpreter start-up"] += 1
            continue
        assert "Traceback" not in r["err"], where
        partial = r["log"].with_name(r["log"].name + ".partial")
        assert not partial.exists(), where  # every log that was opened was finished
        if r["rc"] == -r["signum"]:
            # the signal's default action: only where no Python code of ours runs - before the
            # interpreter reached the entry point (nothing started), or in its finalization
            # after the command had finished (which restores the default handlers)
            if r["log"].exists():
                assert "stabilization error std" in r["out"], where
                assert read_run(r["log"])[1]["result"]["fault"] == "", where
            else:
                raise AssertionError(f"killed by the default action while hil ran: {where}")
        elif r["rc"] == 0:  # only a run that had finished its loop when the signal came
            assert r["sent"] is None or r["after_signal_s"] < SWALLOWED_S, where
        elif r["rc"] == 3:
            ticks, meta = read_run(r["log"])
            if "/hil/tick" in ticks:  # (none when it stopped in the zeroing, outputs at 0 V)
                tick = ticks["/hil/tick"]
                assert int(tick["status"][-1]) & SAFE, where  # the zeroing write: last row
                assert tick["az_command_v"][-1] == 0.0 and tick["el_command_v"][-1] == 0.0, where
            else:
                assert meta["result"]["ticks"] == "0", where
            assert "stopped by the operator" in meta["result"]["fault"], where
            assert meta["rig"]["outputs_at_stop_v"] == "[0.0, 0.0]", where
            assert len(r["err"].strip().splitlines()) == 1, where
        else:
            assert r["rc"] == 130, where
            assert "nothing was armed" in r["err"] or "interrupted" in r["err"], where
            if r["log"].exists():
                read_run(r["log"])  # finished and readable
        outcomes[r["rc"] if r["rc"] >= 0 else "default action"] += 1
    # the offsets cover start-up and the loop body: both stop paths are exercised
    print("outcomes of the 30 signals:", outcomes)
    assert outcomes[3] >= 5 and outcomes[130] >= 5, outcomes


def test_the_scheduler_reads_the_flag_before_arming(sim_rig):
    spec = sim_rig.spec
    from drivers.simulated import SimulatedRig

    rig = SimulatedRig(spec, find_profile("yaw-1hz").base_arrays(), 1)
    stream = R.RecordStream([])
    flag = bytearray(1)
    flag[0] = signal.SIGTERM
    sched = Scheduler(rig, FusedLoop(spec), stream, 100, SafetyMonitor(spec), stop=flag)
    with pytest.raises(StopRequested):
        sched.run()
    assert not sched.armed and rig.last_volts == (0.0, 0.0) and stream.rows_total == 0


def test_a_flag_set_mid_run_stops_at_the_next_tick_and_logs_the_zeroing_write(sim_rig):
    from drivers.simulated import SimulatedRig

    spec = sim_rig.spec
    rig = SimulatedRig(spec, find_profile("yaw-1hz").base_arrays(), 1)
    rows = []

    class Keep:
        def consume(self, block):
            rows.append(block.copy())

        def close(self):
            pass

    flag = bytearray(1)

    class Stopper(FusedLoop):
        def step(self, s, row):
            super().step(s, row)
            if s.tick == 700:
                flag[0] = signal.SIGINT

    sched = Scheduler(
        rig,
        Stopper(spec, "sdf-lqr"),
        R.RecordStream([Keep()]),
        5000,
        SafetyMonitor(spec),
        stop=flag,
    )
    with pytest.raises(LoopFault, match=r"stopped by the operator \(SIGINT\)"):
        sched.run()
    log = np.concatenate(rows)
    assert int(log[-1, R.STATUS]) & SAFE and (log[-1, CMD] == 0).all()
    assert not (log[:-1, R.STATUS].astype(int) & SAFE).any()
    assert log[-1, R.T] == pytest.approx(log[-2, R.T] + 1e-3)  # the tick after the last one
    assert rig.last_volts == (0.0, 0.0)


def test_a_safety_stop_logs_the_tripping_tick_with_zero_commands(sim_rig, tmp_path):
    from hil.config.faults import FaultPlan

    plan = FaultPlan.model_validate(
        {"faults": [{"kind": "encoder_jump", "axis": "el", "offset_deg": 90.0, "start_s": 1.0}]}
    )
    req = RunRequest(
        rig=sim_rig,
        profile=find_profile("yaw-1hz"),
        axis="az",
        duration_s=3,
        log_path=tmp_path / "trip.mcap",
        faults=plan,
    )
    with pytest.raises(LoopFault, match="over-angle"):
        run_test(req)
    tick = read_run(tmp_path / "trip.mcap")[0]["/hil/tick"]
    assert int(tick["status"][-1]) & SAFE and tick["el_command_v"][-1] == 0.0
    assert tick["t"][-1] > tick["t"][-2]  # its own row, at the tick that tripped


def test_a_stop_request_before_arming_builds_nothing(sim_rig, tmp_path):
    hil_stop.request(signal.SIGTERM)
    try:
        with pytest.raises(StopRequested, match="SIGTERM"):
            run_test(
                RunRequest(
                    rig=sim_rig,
                    profile=find_profile("yaw-1hz"),
                    axis="az",
                    duration_s=2,
                    log_path=tmp_path / "x.mcap",
                )
            )
    finally:
        hil_stop.clear()
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "x.mcap.partial").exists()

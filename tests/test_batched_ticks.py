"""Same seed, same bytes: the batched virtual-time path (compiled blocks of ticks,
hil.loop.batch) against the tick-by-tick path, both run here, on every shipped profile x
controller x axis, on the fault plans of the safety tests, across block boundaries, and at
safety trips inside a block."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from hil.config.faults import load_faults
from hil.config.paths import profiles_dir
from hil.config.rigfile import load_rig
from hil.loop.run import RunRequest, run_outcome
from hil.profiles.loader import find_profile

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from tick_digests import cases  # noqa: E402

RIG = profiles_dir() / "rigs" / "simulated.toml"


def _ticks(path: Path) -> list[tuple[int, bytes]]:
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        return [
            (m.log_time, bytes(m.data))
            for _s, _c, m in reader.iter_messages(topics=["/hil/tick"], log_time_order=True)
        ]


def both_paths(tmp: Path, name: str, rig=RIG, **kw):
    """The run tick by tick and batched: (result, ticks) of each."""
    out = []
    for batch in (False, True):
        req = RunRequest(
            rig=load_rig(rig),
            log_path=tmp / f"{name}-{'batch' if batch else 'ticks'}.mcap",
            batch=batch,
            **({"settle_s": 0.1, "seed": 3} | kw),
        )
        res = run_outcome(req)
        out.append((res, _ticks(Path(res.log))))
    return out


def assert_same(tick, batch) -> None:
    (r0, m0), (r1, m1) = tick, batch
    assert len(m0) == len(m1) == r0.ticks + (1 if r0.fault else 0) or len(m0) == len(m1)
    differ = [i for i, (a, b) in enumerate(zip(m0, m1)) if a != b]
    assert not differ, f"{len(differ)} of {len(m0)} /hil/tick messages differ, first #{differ[0]}"
    assert len(m0) == len(m1)
    assert (r0.ticks, r0.fault, r0.events) == (r1.ticks, r1.fault, r1.events)
    assert r0.stabilization_std_urad == r1.stabilization_std_urad


@pytest.mark.parametrize(("profile", "axis", "controller"), cases())
def test_every_shipped_case_gives_the_same_bytes_batched(tmp_path, profile, axis, controller):
    # 0.3 s after zeroing: every kernel on its path, every profile's start; the long runs and
    # the block boundaries are the tests below
    tick, batch = both_paths(
        tmp_path,
        "case",
        profile=find_profile(profile),
        axis=axis,
        controller=controller,
        duration_s=0.3,
    )
    assert_same(tick, batch)
    assert batch[0].extra.get("batched") is True and tick[0].extra.get("batched") is False


FAULTS = [
    'kind = "compute_stall"\nstall_s = 0.002\nstart_s = 0.9\nend_s = 0.901\n',
    'kind = "gyro_frame_loss"\nstart_s = 1.2\nend_s = 1.23\n',
    'kind = "nan_value"\nchannel = 2\nstart_s = 1.2\n',
    'kind = "encoder_jump"\naxis = "el"\noffset_deg = 75\nstart_s = 1.2\n',
    'kind = "encoder_jump"\naxis = "az"\noffset_deg = 5\nstart_s = 1.2\n',
    'kind = "disturbance_torque"\naxis = "az"\ntorque_nm = 9.5\nstart_s = 1.2\n',
    'kind = "disturbance_torque"\naxis = "az"\ntorque_nm = 0.3\nstart_s = 1.2\nend_s = 1.4\n',
    'kind = "driver_exception"\nstart_s = 1.2\n',
    'kind = "channel_saturated"\nchannel = 4\nstart_s = 1.1\nend_s = 1.6\n',
    'kind = "channel_stuck"\nchannel = 1\nstart_s = 1.1\nend_s = 1.3\n',
    'kind = "channel_dropped"\nchannel = 7\nstart_s = 1.1\nend_s = 1.3\n',
    'kind = "noise_burst"\nsignal = "accel"\nfactor = 20\nstart_s = 1.1\nend_s = 1.5\n',
    'kind = "delay_step"\ndelay_s = 0.002\nstart_s = 1.1\nend_s = 1.5\n',
]


@pytest.mark.parametrize("fault", FAULTS, ids=[f.split('"')[1] for f in FAULTS])
@pytest.mark.parametrize("controller", ["accel-loop", "sdf-ff"])
def test_fault_plans_give_the_same_bytes_batched(tmp_path, fault, controller):
    plan = tmp_path / "faults.toml"
    plan.write_text("[[faults]]\n" + fault)
    tick, batch = both_paths(
        tmp_path,
        "fault",
        profile=find_profile("yaw-2hz"),
        axis="az",
        controller=controller,
        duration_s=2.4,  # blocks before, around and after the window
        faults=load_faults(plan, "simulated"),
    )
    assert_same(tick, batch)


def _rig_with(tmp: Path, extra: str) -> Path:
    path = tmp / "rig.toml"
    path.write_text(RIG.read_text() + "\n" + extra)
    return path


@pytest.mark.parametrize(
    ("safety", "why"),
    [
        # limits the chirp's bearing reaches only seconds in (encoder steps of 2 counts a
        # tick from ~2.7 s, |angle| > 0.026 deg after ~1 s): the trips fall inside blocks
        ("[safety]\nmax_rate_dps = 0.45\n", "over-speed"),
        ("[safety]\nmax_angle_deg = [0.026, 10.0]\n", "over-angle"),
    ],
)
def test_a_safety_trip_inside_a_block_stops_at_the_same_tick(tmp_path, safety, why):
    tick, batch = both_paths(
        tmp_path,
        "trip",
        rig=_rig_with(tmp_path, safety),
        profile=find_profile("yaw-chirp-1-20hz"),
        axis="az",
        duration_s=4.0,
    )
    assert why in (tick[0].fault or ""), tick[0].fault
    assert tick[0].ticks > 1000  # the trip fell inside a block, not on the first tick
    assert_same(tick, batch)


def test_a_long_run_on_the_5khz_estimator_crosses_blocks_bit_for_bit(tmp_path):
    tick, batch = both_paths(
        tmp_path,
        "long",
        rig=profiles_dir() / "rigs" / "simulated-5khz.toml",
        profile=find_profile("yaw-random-0.2-3hz"),
        axis="az",
        controller="sdf-lqr",
        duration_s=3.7,  # three full blocks and a partial one
    )
    assert_same(tick, batch)
    ts = np.array([t for t, _ in batch[1]])
    assert np.all(np.diff(ts) == 1_000_000)  # every tick, once, in order


def test_a_controller_without_a_compiled_step_runs_tick_by_tick_and_says_so(
    tmp_path, monkeypatch, capsys
):
    from hil.control.kind import controller_kind
    from hil.loop import run as run_mod

    kind = controller_kind("standard")
    monkeypatch.setattr(type(kind), "compiled", lambda self, ctl: None)
    monkeypatch.setattr(run_mod, "_SAID", set())
    for _ in range(2):
        res = run_outcome(
            RunRequest(
                rig=load_rig(RIG),
                profile=find_profile("yaw-1hz"),
                axis="az",
                duration_s=0.2,
                settle_s=0.0,
                log_mode="none",
            )
        )
        assert res.extra["batched"] is False
    err = capsys.readouterr().err
    assert err.count("declares no compiled step") == 1, err


def test_a_stop_between_blocks_ends_the_run_at_the_next_block_with_the_zeroing_write(sim_rig):
    """The stop flag is read before every block: set while block 3 is pushed, the run stops
    before block 4, and the log ends with the zeroing write one period after the last tick."""
    import signal

    from drivers.simulated import SimulatedRig
    from hil.loop.fused_loop import FusedLoop
    from hil.loop.safety import SafetyMonitor
    from hil.loop.scheduler import LoopFault, Scheduler
    from hil.record import layout as R
    from hil.rig.interface import Status

    spec = sim_rig.spec
    rig = SimulatedRig(spec, find_profile("yaw-1hz").base_arrays(), 1)
    flag = bytearray(1)
    rows = []

    class Keep:
        def consume(self, block):
            rows.append(block.copy())
            if sum(len(r) for r in rows) >= 3000:
                flag[0] = signal.SIGINT

        def close(self):
            pass

    sched = Scheduler(
        rig,
        FusedLoop(spec, "lte"),
        R.RecordStream([Keep()]),
        20_000,
        SafetyMonitor(spec),
        stop=flag,
        batch=True,
    )
    assert sched.batches is not None
    with pytest.raises(LoopFault, match=r"stopped by the operator \(SIGINT\)"):
        sched.run()
    log = np.concatenate(rows)
    assert 3000 <= sched.ticks_done <= 3001  # the first tick, then whole blocks of 1000
    assert len(log) == sched.ticks_done + 1
    assert int(log[-1, R.STATUS]) & int(Status.SAFE_STATE)
    assert log[-1, R.INDEX["az_command_v"]] == log[-1, R.INDEX["el_command_v"]] == 0.0
    assert np.allclose(np.diff(log[:, R.T]), 1e-3)  # every tick once, the safe row one after
    assert rig.last_volts == (0.0, 0.0)


def test_sigint_during_a_batched_campaign_stops_every_process_and_resume_completes(tmp_path):
    """The local pool: runs in flight stop at their next block (exit 3), the workers go with
    the campaign, the rows say which runs were aborted, and --resume runs those again."""
    import json
    import signal
    import subprocess
    import time

    from tests.conftest import HIL, ROOT, child_pids, still_running

    camp = tmp_path / "c.toml"
    camp.write_text(
        'name = "c"\nrig = "simulated"\nduration_s = 120.0\nsettle_s = 0.5\n'
        '[[group]]\naxes = ["az"]\ncontrollers = ["standard", "lte"]\n'
        'profiles = ["yaw-1hz", "yaw-5hz"]\n'
    )
    out = tmp_path / "out"
    cmd = HIL + ["campaign", str(camp), "--out", str(out), "--jobs", "2", "--no-report"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        kids, end = child_pids(proc.pid, at_least=2), time.monotonic() + 120
        assert len(kids) >= 2, kids
        while time.monotonic() < end and not list((out / "mcap").glob("*.mcap.partial")):
            time.sleep(0.05)  # a run is in flight: its log is being written
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=60)
        took = time.monotonic() - t0
        # ~0.5 s here (a block is ~20 ms); the bound is the dask test's (two CPU hogs on the
        # 2 cores: 5 s); the failure guarded against runs the 120 s runs in flight to their end
        assert code == 3 and took < 10.0, (code, took, proc.stderr.read()[-500:])
        assert not still_running(kids, within_s=2.5)
    finally:
        proc.kill()
        proc.wait()
    rows = json.loads((out / "results.json").read_text())["runs"]
    assert rows and {r["status"] for r in rows} <= {"ok", "aborted"}
    assert any(r["status"] == "aborted" for r in rows)
    from hil.record.mcap_read import read_run

    logged = [r for r in rows if r["mcap"]]  # (a run stopped before its log opened has none)
    assert logged
    for r in logged:  # every log finished and indexed, an aborted one ending in the safe
        topics = read_run(out / r["mcap"])[0]  # state (a stop during zeroing logs no tick)
        if r["status"] == "aborted" and "/hil/tick" in topics:
            ticks = topics["/hil/tick"]
            assert int(ticks["status"][-1]) & 1024 and ticks["az_command_v"][-1] == 0.0
        else:
            assert r["status"] == "aborted" or len(topics["/hil/tick"]) == 120_000
    res = subprocess.run(
        cmd + ["--resume", "--json"], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, res.stderr[-1000:]
    after = json.loads((out / "results.json").read_text())["runs"]
    assert len(after) == 4 and all(r["status"] == "ok" for r in after)

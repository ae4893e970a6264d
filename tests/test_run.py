"""End to end on the simulated rig: the thesis's figure of merit, the MCAP log, determinism, faults."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

import hil.loop.run as run_module
from drivers.simulated import SimulatedRig
from tests.conftest import PROFILES, ROOT, hil_argv, invoke_hil
from hil.cli.main import main
from hil.record.mcap_read import read_run
from hil.rig.interface import Status
from hil.profiles.loader import find_profile
from hil.loop.run import RunRequest, run_outcome, run_test
from hil.loop.scheduler import LoopFault


@pytest.fixture(scope="module")
def az_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("az")
    runner = CliRunner()
    results = []
    for name in ("a.mcap", "b.mcap"):
        res = runner.invoke(
            main,
            hil_argv(
                "run --axis az --controller standard --profile yaw-1hz --duration 20 --seed 1 --json --log",
                out / name,
            ),
        )
        assert res.exit_code == 0, res.output
        results.append(json.loads(res.output))
    return results


def test_azimuth_standard_1hz_matches_the_thesis(az_runs):
    r = az_runs[0]
    # acceptance band 15-60 urad around the thesis's 31 (Table 3.2, simulation): the plant here is
    # a rigid inertia with Coulomb friction only (no compliance, cogging or coupling yet)
    assert 15 <= r["stabilization_std_urad"] <= 60
    assert r["ticks"] == 20000
    assert r["true_angle_std_urad"] > 0


def test_elevation_is_stabilized_better_than_azimuth(tmp_path):
    # on the main job's rig, whose designs are calibrated on Table 3.2's 1 Hz column (the default
    # rig's are the thesis's design points, which do not pin the cells: its elevation standard is
    # soft at 1 Hz, 33.7 against the azimuth's 27.7 urad by the loop model; docs/table-3.2.md)
    rig = PROFILES / "rigs" / "simulated-thesis.toml"
    out = {}
    for axis, profile in (("az", "yaw-1hz"), ("el", "pitch-1hz")):
        res = invoke_hil(
            f"run --axis {axis} --profile {profile} --duration 20 --seed 1 --json --rig", rig
        )
        assert res.exit_code == 0, res.output
        out[axis] = json.loads(res.output)["stabilization_std_urad"]
    # the thesis's reason (3.5.3): elevation's friction-to-inertia ratio is ~1 vs 3.5
    assert out["el"] < out["az"], out


def test_log_has_one_message_per_tick_and_the_run_metadata(az_runs):
    topics, meta = read_run(az_runs[0]["log"])
    assert sorted(topics) == ["/hil/events", "/hil/tick", "/hil/timing"]
    assert len(topics["/hil/tick"]) == 20000
    timing = topics["/hil/timing"]  # the machine's timing of every tick, same tick times
    assert len(timing) == 20000 and (timing["t"] == topics["/hil/tick"]["t"]).all()
    assert (timing["compute_us"] > 0).all() and (timing["lateness_us"] == 0).all()
    assert np.allclose(np.diff(topics["/hil/tick"]["t"]), 1e-3)
    run = meta["run"]
    for key in ("rig_toml", "profile", "controller", "seed", "package_version", "start_time_utc"):
        assert run[key]
    assert (
        run["profile"] == "yaw-1hz"
        and run["seed"] == "1"
        and 'kind = "simulated"' in run["rig_toml"]
    )
    # the logged error reproduces the reported figure (settle 1 s = first 1000 ticks)
    err = topics["/hil/tick"]["az_stabilization_error"][1000:]
    assert err.std() * 1e6 == pytest.approx(az_runs[0]["stabilization_std_urad"], rel=1e-9)


def _tick_payload_digest(log) -> str:
    import hashlib

    from mcap.reader import make_reader

    h = hashlib.sha256()
    with open(log, "rb") as fh:
        for _schema, _channel, message in make_reader(fh).iter_messages(topics=["/hil/tick"]):
            h.update(message.log_time.to_bytes(8, "little") + message.data)
    return h.hexdigest()


def test_same_seed_gives_byte_identical_payloads(az_runs):
    # the whole /hil/tick channel, payload bytes and log times: the machine's timing is on
    # /hil/timing, apart
    assert _tick_payload_digest(az_runs[0]["log"]) == _tick_payload_digest(az_runs[1]["log"])
    assert az_runs[0]["stabilization_std_urad"] == az_runs[1]["stabilization_std_urad"]


def test_same_seed_gives_the_same_tick_bytes_across_processes(tmp_path):
    import subprocess

    from tests.conftest import HIL, hil_argv, ROOT

    logs = [tmp_path / f"p{i}.mcap" for i in range(2)]
    for log in logs:  # two interpreters: nothing shared but the files
        res = subprocess.run(
            HIL
            + hil_argv(
                "run --axis el --controller sdf-lqr --profile pitch-2hz --duration 3 --seed 7 --log",
                log,
            ),
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert res.returncode == 0, res.stderr
    assert _tick_payload_digest(logs[0]) == _tick_payload_digest(logs[1])
    t0, t1 = (read_run(log)[0]["/hil/timing"] for log in logs)
    assert len(t0) == len(t1) == 3000 and not (t0["compute_us"] == t1["compute_us"]).all()


class FailingRig(SimulatedRig):
    """The software plant with a driver fault injected at a given tick."""

    fail_at = 1234

    def read(self, sample):
        if self._tick == self.fail_at:
            raise OSError("serial card stopped answering")
        super().read(sample)


def test_fault_drives_outputs_to_zero_and_keeps_every_recorded_tick(sim_rig, tmp_path, monkeypatch):
    rigs = []

    def build(rig, base_motion, seed, faults=None, loop_start_s=0.0, realtime=False):
        rigs.append(FailingRig(rig.spec, base_motion, seed, faults, loop_start_s))
        return rigs[-1]

    monkeypatch.setattr(run_module, "build_rig", build)
    log = tmp_path / "fault.mcap"
    req = RunRequest(
        rig=sim_rig, profile=find_profile("yaw-1hz"), axis="az", duration_s=5, log_path=log
    )
    with pytest.raises(LoopFault, match="serial card stopped answering"):
        run_test(req)
    assert rigs[0].last_volts == (0.0, 0.0)
    topics, meta = read_run(log)  # the official reader accepts the file: it was finished
    loop_ticks = FailingRig.fail_at - int(sim_rig.spec.zeroing.duration_s * 1000)  # after zeroing
    ticks = topics["/hil/tick"]
    assert len(ticks) == loop_ticks + 1  # every tick, then the zeroing write as its own row
    assert ticks["status"][-1] & int(Status.SAFE_STATE) and ticks["az_command_v"][-1] == 0.0
    assert meta["result"]["fault"].startswith("OSError")
    assert run_outcome(req).ticks == loop_ticks  # the figures so far, as a value


def test_profiles_lists_the_table_3_1_set():
    res = CliRunner().invoke(main, ["profiles", "--json"])
    assert res.exit_code == 0
    rows = {r["name"]: r for r in json.loads(res.output)}
    for motion in ("yaw", "pitch"):
        for f in ("0.5", "1", "2", "5", "10"):
            assert f"{motion}-{f}hz" in rows
    assert rows["yaw-1hz"]["amplitude"] == 9.5 and rows["pitch-10hz"]["frequency"] == 10.0
    assert set(rows["yaw-1hz"]) >= {"name", "kind", "frequency", "amplitude"}


def test_unknown_profile_is_bad_input():
    res = CliRunner().invoke(main, ["run", "--axis", "az", "--profile", "yaw-3hz"])
    assert res.exit_code == 2 and "no profile named 'yaw-3hz'" in res.output


def test_a_run_without_log_writes_under_hil_runs_not_the_checkout(tmp_path, monkeypatch):
    """Default outputs follow $HIL_RUNS (the suite points it at a folder of its own, so tests
    leave no files in the checkout's runs/)."""
    import os

    from click.testing import CliRunner

    from hil.cli.main import main

    monkeypatch.setenv("HIL_RUNS", str(tmp_path / "runs-here"))
    before = set(os.listdir(ROOT / "runs")) if (ROOT / "runs").is_dir() else set()
    res = CliRunner().invoke(
        main,
        [
            "run",
            "--axis",
            "az",
            "--profile",
            "yaw-1hz",
            "--duration",
            "0.5",
            "--settle",
            "0.1",
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    log = json.loads(res.output)["log"]
    assert log.startswith(str(tmp_path / "runs-here")) and os.path.isfile(log)
    after = set(os.listdir(ROOT / "runs")) if (ROOT / "runs").is_dir() else set()
    assert after == before

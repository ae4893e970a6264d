"""hil replay: offline software-in-the-loop on recorded raw signals, and republishing to Zenoh."""

import json
import socket
import threading
import time

import numpy as np
import pytest
import zenoh

from tests.conftest import invoke_hil
from hil.record.mcap_read import read_run
from hil.loop.replay import replay_offline, replay_publish
from hil.record.telemetry import decode, session_config


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    log = tmp_path_factory.mktemp("rp") / "run.mcap"
    res = invoke_hil(
        "run --axis el --controller accel-loop --profile pitch-2hz --duration 4 --json --log", log
    )
    assert res.exit_code == 0, res.output
    return log, json.loads(res.output)


def test_offline_replay_with_the_same_controller_reproduces_the_run(recorded, tmp_path):
    log, result = recorded
    r = replay_offline(log, tmp_path / "same.mcap")
    # the same loop on the same raw signals: the same numbers (to float summation order)
    assert r["recorded_stabilization_std_urad"] == pytest.approx(
        result["stabilization_std_urad"], rel=1e-12
    )
    assert r["torque_difference_rms_nm"] < 1e-12 and r["torque_correlation"] > 0.999999
    assert r["fused_rate_difference_rms_dps"] < 1e-9  # the estimator agrees with the recording
    assert "stabilization_std_urad" not in r  # open loop cannot measure the replay's own
    a = read_run(log)[0]["/hil/tick"]
    b = read_run(tmp_path / "same.mcap")[0]["/hil/tick"]
    assert np.array_equal(a["el_command_v"], b["el_command_v"])


def test_offline_replay_with_another_controller_compares_commands(recorded, tmp_path):
    log, _ = recorded
    r = replay_offline(log, tmp_path / "other.mcap", "standard")
    assert r["controller"] == "standard" and r["recorded_controller"] == "accel-loop"
    assert r["torque_difference_rms_nm"] > 1e-4  # different commands on identical data
    assert r["torque_correlation"] < 0.999
    assert read_run(tmp_path / "other.mcap")[1]["run"]["replay"] == "offline"


def test_the_offline_replay_says_what_it_measures_and_names_its_log_as_the_help_does(
    recorded, tmp_path
):
    import shutil

    log, _ = recorded
    copy = tmp_path / "run.mcap"
    shutil.copy(log, copy)
    res = invoke_hil("replay --offline", copy)
    assert res.exit_code == 0, res.output
    assert (tmp_path / "run.replay-accel-loop.mcap").is_file()  # the recorded controller
    assert "not accel-loop's" in res.output and "hil run measures that" in res.output
    res = invoke_hil("replay --offline --controller sdf-lqr", copy)
    assert (tmp_path / "run.replay-sdf-lqr.mcap").is_file()
    assert "correlation" in res.output and "not sdf-lqr's" in res.output


def test_republish_reaches_a_subscriber(recorded):
    log, _ = recorded
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    endpoint = f"tcp/127.0.0.1:{port}"
    got = []
    done = {}

    def publish():
        done["r"] = replay_publish(log, speed=4.0, rig_id="rp", listen=endpoint)

    th = threading.Thread(target=publish)
    th.start()
    sub = zenoh.open(session_config(connect=endpoint))
    sub.declare_subscriber(
        "hil/rp/telemetry/loop", lambda x: got.append(decode(x.payload.to_bytes()))
    )
    th.join(60)
    time.sleep(0.3)
    sub.close()
    assert done["r"]["samples"] == 400  # 4 s at 100 Hz
    assert got and got[-1][1]["t"][-1] == pytest.approx(4.99, abs=0.02)  # zeroing 1 s + 4 s


def test_the_foxglove_layout_plots_fields_that_the_log_has():
    from hil.record import layout as R
    from tests.conftest import ROOT

    layout = json.loads((ROOT / "tools" / "foxglove-layout.json").read_text())
    panels = dict(layout["configById"])
    log_panel = panels.pop("RosOut!events")  # the run events on the timeline (foxglove.Log)
    assert log_panel["topicToRender"] == R.EVENTS_TOPIC
    assert set(panels) == {"Plot!error", "Plot!rates", "Plot!accel", "Plot!torque"}
    for panel in panels.values():
        for path in panel["paths"]:
            topic, field = path["value"].rsplit(".", 1)
            assert (topic, field in R.FIELDS) == (R.TICK_TOPIC, True) or (
                topic,
                field in R.TIMING_FIELDS,
            ) == (R.TIMING_TOPIC, True), path

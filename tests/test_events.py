"""Run events on the log's timeline: a ``/hil/events`` topic of schema foxglove.Log (JSON), read
back with the official MCAP reader, on virtual-time and wall-clock runs, clean and faulted."""

from __future__ import annotations

import json


from click.testing import CliRunner
from mcap.reader import make_reader

from hil.cli.main import main
from hil.record.mcap_read import read_run

from .conftest import PROFILES, wall_clock_rig_text, wall_clock_rig


def _events(path):
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        out = []
        for schema, channel, message in reader.iter_messages(topics=["/hil/events"]):
            assert schema.name == "foxglove.Log" and schema.encoding == "jsonschema"
            assert channel.message_encoding == "json"
            m = json.loads(message.data)
            t_ns = m["timestamp"]["sec"] * 10**9 + m["timestamp"]["nsec"]
            assert message.log_time == t_ns
            t = t_ns * 1e-9
            out.append((t, m["level"], m["message"]))
    return out


def _run(tmp_path, *extra):
    log = tmp_path / "run.mcap"
    args = ["run", "--axis", "az", "--profile", "yaw-1hz", "--duration", "2", "--log", str(log)]
    res = CliRunner().invoke(main, args + list(extra))
    return res, log


def test_a_clean_run_has_armed_started_and_finished_on_its_timeline(tmp_path):
    res, log = _run(tmp_path)
    assert res.exit_code == 0, res.output
    ev = _events(log)
    assert [m.split(",")[0].split(":")[0] for _t, _l, m in ev] == [
        "armed",
        "loop started",
        "finished",
    ]
    assert [lvl for _t, lvl, _m in ev] == [2, 2, 2]
    ticks = read_run(log)[0]["/hil/tick"]
    assert abs(ev[1][0] - ticks["t"][0]) <= 1e-3  # the loop's first tick
    assert abs(ev[2][0] - (ticks["t"][0] + 2.0)) <= 2e-3
    events = read_run(log)[0]["/hil/events"]  # our reader returns them too
    assert list(events["level"]) == [2, 2, 2]


def test_a_fault_is_an_error_with_its_reason_on_the_timeline(tmp_path):
    plan = tmp_path / "plan.toml"
    plan.write_text('[[faults]]\nkind = "driver_exception"\nstart_s = 0.5\n')
    res, log = _run(tmp_path, "--faults", str(plan))
    assert res.exit_code == 3, res.output
    ev = _events(log)
    assert ev[-1][1] == 4 and "driver_exception" in ev[-1][2] and "outputs at 0 V" in ev[-1][2]
    assert abs(ev[-1][0] - (ev[1][0] + 0.5)) < 0.01


def test_a_wall_clock_run_writes_its_events_through_the_recorder(tmp_path):
    import time

    res, log = _run(tmp_path, "--realtime", "--no-fifo", "--rig", wall_clock_rig(tmp_path))
    assert res.exit_code == 0, res.output
    events = _events(log)
    assert [lvl for _t, lvl, _m in events] == [2, 2, 2]
    # log times are Unix (a viewer shows the time of day), the messages' t is run time
    topics, meta = read_run(log)
    assert meta["run"]["log_times"].startswith("Unix")
    tick0 = float(meta["clock"]["tick0_unix_s"])
    assert abs(tick0 - time.time()) < 120
    with open(log, "rb") as fh:
        for _s, _c, m in make_reader(fh).iter_messages(topics=["/hil/tick"]):
            t = topics["/hil/tick"]["t"][0]
            assert m.log_time == int(round(t * 1e9)) + int(round(tick0 * 1e9))
            break
    # loop started: at the first tick's log time, to the ns rounding of both stamps; on a loaded
    # machine the wall clock may skip ticks between zeroing and the first tick, and the event
    # said the nominal end of zeroing (3-213 ms early) until it took the first tick's time
    assert abs(events[1][0] - (tick0 + topics["/hil/tick"]["t"][0])) < 2e-6


def test_a_controller_switch_is_a_warning_on_the_timeline(tmp_path):
    plan = tmp_path / "sat.toml"
    plan.write_text(
        '[[faults]]\nkind = "channel_saturated"\nchannel = 4\nstart_s = 0.5\nend_s = 1.0\n'
    )
    log = tmp_path / "sw.mcap"
    args = ["run", "--axis", "az", "--profile", "yaw-1hz", "--controller", "sdf-lqr"]
    args += ["--duration", "2", "--faults", str(plan), "--log", str(log)]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    warnings = [m for _t, lvl, m in _events(log) if lvl == 3]
    assert any("fallback to standard" in m for m in warnings), warnings
    assert PROFILES.is_dir()


def _free_port():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ended_state(tmp_path, safety: str, rig_id: str, interrupt: bool = False):
    """Run 3 s on the wall clock with telemetry; poll ``hil monitor --once --json`` until the
    rig reports how the run ended (its status lingers after the run: telemetry.linger_s).
    ``interrupt``: SIGINT the run once the console sees it running, armed (the operator's
    Ctrl-C)."""
    import subprocess
    import sys
    import time

    from .conftest import ROOT

    port = _free_port()
    rig = tmp_path / f"{rig_id}.toml"
    rig.write_text(
        wall_clock_rig_text(
            safety,
            f'\n[telemetry]\nenabled = true\nrig_id = "{rig_id}"\nlisten = "tcp/127.0.0.1:{port}"\n'
            "linger_s = 3.0\n",
        )
    )
    args = [sys.executable, "-m", "hil.cli", "run", "--rig", str(rig), "--axis", "az"]
    args += ["--profile", "yaw-1hz", "--duration", "2", "--realtime", "--no-fifo"]
    args += ["--log", str(tmp_path / f"{rig_id}.mcap")]
    proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        end = time.monotonic() + 60
        seen = []
        while time.monotonic() < end:
            res = CliRunner().invoke(
                main,
                [
                    "monitor",
                    "--once",
                    "--json",
                    "--rig-id",
                    rig_id,
                    "--connect",
                    f"tcp/127.0.0.1:{port}",
                ],
            )
            status = json.loads(res.stdout.splitlines()[-1])
            seen.append(status["state"])
            armed = status.get("ticks", 0) > 200  # the loop has logged ticks: it is armed
            if interrupt and status["state"] == "running" and armed and proc.poll() is None:
                import signal

                proc.send_signal(signal.SIGINT)
                interrupt = False
            if status["state"] in ("fault", "finished", "stopped"):
                return status, res.exit_code, seen, proc
            time.sleep(0.2)
        raise AssertionError(f"no end state seen: {seen[-5:]}")
    finally:
        proc.wait(timeout=60)


def test_the_console_learns_the_fault_and_exits_non_zero(tmp_path):
    status, code, seen, proc = _ended_state(tmp_path, "max_angle_deg = [0.0005, 60.0]\n", "tripped")
    assert status["state"] == "fault" and "az over-angle" in status["fault"], status
    assert code == 3
    assert proc.returncode == 3


def test_an_operator_stop_is_a_stop_on_the_console_not_a_fault(tmp_path):
    status, code, seen, proc = _ended_state(tmp_path, "", "ctrlc", interrupt=True)
    assert status["state"] == "stopped" and "stopped by the operator (SIGINT)" in status["fault"]
    assert code == 0  # --once exits non-zero on a fault only
    assert proc.returncode == 3  # the run itself: stopped safely
    assert "running" in seen


def test_the_console_learns_a_clean_finish_with_the_result(tmp_path):
    status, code, seen, proc = _ended_state(tmp_path, "", "clean")
    assert status["state"] == "finished" and status["fault"] is None, status
    assert status["result"]["stabilization_std_urad"] > 0
    assert code == 0 and proc.returncode == 0
    assert "running" in seen  # the console saw the run live first

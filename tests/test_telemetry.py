"""Live telemetry over Zenoh on loopback: effective configs, payloads, a real run with an
independent subscriber, the status queryable, and the console in a pseudo-terminal."""

import json
import os
import pty
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import zenoh

from hil.record import layout as R
from hil.cli.monitor import query_status
from hil.record.telemetry import FIELDS, TelemetryPacker, decode, session_config
from tests.conftest import HIL, PIPES, PROFILES, ROOT, hil_argv, hil_process, wall_clock_rig_text


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_every_default_session_is_loopback_only_without_scouting():
    for conf in (
        session_config(listen="tcp/127.0.0.1:7447"),
        session_config(connect="tcp/127.0.0.1:7447"),
    ):
        assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
        assert json.loads(conf.get_json("scouting/gossip/enabled")) is False
        eps = json.loads(conf.get_json("listen/endpoints")) + json.loads(
            conf.get_json("connect/endpoints")
        )
        assert eps and all(e.startswith("tcp/127.0.0.1:") for e in eps)
    with pytest.raises(ValueError, match="loopback"):
        session_config(listen="tcp/0.0.0.0:7447")
    with pytest.raises(ValueError, match="loopback"):
        session_config(connect="tcp/192.168.1.10:7447")


def test_the_rig_files_listen_on_loopback_only():
    from hil.config.rigfile import load_rig
    from hil.config.validation import ConfigError

    for name in ("simulated", "bench", "bench-sim"):
        assert load_rig(PROFILES / "rigs" / f"{name}.toml").spec.telemetry.listen.startswith(
            "tcp/127.0.0.1:"
        )
    bad = ROOT / "tests" / "_bad_tele.toml"
    try:
        bad.write_text(
            (PROFILES / "rigs" / "simulated.toml").read_text()
            + '\n[telemetry]\nlisten = "tcp/0.0.0.0:7447"\n'
        )
        with pytest.raises(ConfigError, match="telemetry.listen"):
            load_rig(bad)
    finally:
        bad.unlink()


def test_packer_decimates_batches_and_round_trips():
    p = TelemetryPacker(1000.0, 100.0, 10)
    block = np.zeros((1000, R.N_FIELDS))
    block[:, R.T] = np.arange(1000) * 1e-3
    block[:, R.INDEX["az_torque"]] = np.arange(1000)
    out = p.pack(block[:333]) + p.pack(block[333:])  # across block boundaries
    assert len(out) == 10 and all(len(x) < 3072 for x in out)
    seqs, ts = [], []
    for payload in out:
        seq, rows = decode(payload)
        seqs.append(seq)
        ts += rows["t"].tolist()
    assert seqs == list(range(10))
    assert np.allclose(ts, np.arange(0, 1000, 10) * 1e-3, atol=1e-6)  # every 10th tick
    assert set(rows.dtype.names) == set(FIELDS)


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tele")
    port = free_port()
    rig = tmp / "rig.toml"
    rig.write_text(
        wall_clock_rig_text() + f'\n[telemetry]\nenabled = true\nrig_id = "test"\n'
        f'listen = "tcp/127.0.0.1:{port}"\n'
    )
    endpoint = f"tcp/127.0.0.1:{port}"
    sub_session = zenoh.open(session_config(connect=endpoint))
    got, events = [], []
    sub_session.declare_subscriber(
        "hil/test/telemetry/loop", lambda s: got.append(decode(s.payload.to_bytes()))
    )
    sub_session.declare_subscriber(
        "hil/test/events", lambda s: events.append(json.loads(s.payload.to_bytes()))
    )
    run_6s = "--axis az --profile yaw-1hz --duration 6 --realtime --no-fifo --json --log"
    proc = hil_process("run --rig", rig, run_6s, tmp / "t.mcap", **PIPES)
    statuses = []
    deadline = time.monotonic() + 60
    while proc.poll() is None and time.monotonic() < deadline:
        s = query_status(sub_session, "test", timeout_s=0.5)
        statuses.append(s)
        if s["state"] == "running":  # abort is off on this rig: nobody listens on command keys
            sub_session.put("hil/test/command/abort", b"abort")
        time.sleep(0.3)
    out, err = proc.communicate(timeout=60)
    time.sleep(0.5)
    sub_session.close()
    return proc.returncode, out, err, got, events, statuses, endpoint


@pytest.mark.realtime
def test_an_independent_subscriber_receives_the_decimated_telemetry(live_run):
    code, out, err, got, events, statuses, _ = live_run
    assert code == 0, err  # it was sent abort on every status poll: not enabled, not heard
    seqs = sorted(seq for seq, _rows in got)
    span = seqs[-1] - seqs[0] + 1
    assert len(set(seqs)) / span >= 0.999  # >= 99.9 % of what was sent while subscribed
    # 10 messages/s (100 Hz in batches of 10) for 6 s; the subscriber's session reaches the
    # rig's listener only after its connect retry (~1-3 s after the rig starts listening)
    assert span >= 20
    samples = sum(len(rows) for _seq, rows in got)
    assert samples >= 10 * len(got) - 10
    assert [e["event"] for e in events][-1] == "finished"


def test_the_status_queryable_answers_during_the_run(live_run):
    _code, _out, _err, _got, _events, statuses, _ = live_run
    running = [s for s in statuses if s["state"] == "running"]
    assert running and running[-1]["alive"] and running[-1]["controller"] == "standard"
    assert running[-1]["ticks"] > 0 and running[-1]["profile"] == "yaw-1hz"
    assert statuses[-1]["state"] in ("running", "offline")  # the rig is gone after its run
    # the rig's identity, so a stand-in answering on its key or port is visible
    assert running[-1]["run_id"] == "t" and running[-1]["pid"] > 0 and running[-1]["host"]


@pytest.mark.parametrize("stand_in", ["socket", "rig"])
def test_a_taken_telemetry_port_is_refused_before_arming(tmp_path, stand_in):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    if stand_in == "socket":  # any local process listening on the rig's port
        holder = socket.socket()
        holder.bind(("127.0.0.1", port))
        holder.listen()
    else:  # a second rig (a Zenoh peer) already on it
        holder = zenoh.open(session_config(listen=endpoint))
    rig = tmp_path / "rig.toml"
    rig.write_text(
        wall_clock_rig_text() + f'\n[telemetry]\nenabled = true\nlisten = "{endpoint}"\n'
    )
    try:
        res = subprocess.run(
            HIL
            + hil_argv(
                "run --rig",
                rig,
                "--axis az --profile yaw-1hz --duration 5 --realtime --no-fifo --log",
                tmp_path / "x.mcap",
            ),
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        holder.close()
    assert res.returncode == 2, res.stderr
    assert "port is taken" in res.stderr and endpoint in res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.mcap").exists()  # refused before anything was built


def test_monitor_once_json_when_no_rig_is_there():
    port = free_port()
    res = subprocess.run(
        HIL + hil_argv("monitor --once --json --rig-id nobody --connect", f"tcp/127.0.0.1:{port}"),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout) == {"rig_id": "nobody", "state": "offline", "alive": False}


def test_the_console_renders_in_a_pseudo_terminal():
    port = free_port()
    master, slave = pty.openpty()
    env = dict(os.environ, COLUMNS="120", LINES="30", TERM="xterm-256color")
    proc = subprocess.Popen(
        HIL + hil_argv("monitor --rig-id x --connect", f"tcp/127.0.0.1:{port}", "--duration 2"),
        cwd=ROOT,
        stdin=slave,
        stdout=slave,
        stderr=slave,
        env=env,
    )
    os.close(slave)
    text = b""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            chunk = os.read(master, 65536)
        except OSError:
            break
        if not chunk:
            break
        text += chunk
    proc.wait(timeout=60)
    os.close(master)
    screen = text.decode(errors="replace")
    # before any rig answers: what it waits for, not a table of nan
    assert f"waiting for rig x on tcp/127.0.0.1:{port}" in screen and "nan" not in screen


def test_the_console_table_has_fixed_labelled_scales_and_the_end_state():
    import io

    import numpy as np
    from rich.console import Console

    from hil.cli.monitor import TelemetryView, nice_scale, render
    from hil.record import layout as R

    assert [nice_scale(x) for x in (0.3, 1.0, 1.5, 20.0, 21.0, 180.0, 700.0)] == [
        1,
        1,
        2,
        20,
        50,
        200,
        1000,
    ]
    view = TelemetryView()
    view.messages = 3
    view.err["az"].extend([20e-6, -15e-6, 18e-6])
    view.err["el"].extend([2e-6, -1e-6])
    row = np.zeros(1, dtype=[(f, "f8") for f in R.FIELDS + ("lateness_us", "compute_us")])[0]
    view.last = row
    status = {"rig_id": "x", "state": "finished", "result": {"stabilization_std_urad": 12.3}}
    out = io.StringIO()
    Console(file=out, width=160).print(render(view, status, "tcp/127.0.0.1:1"))
    text = out.getvalue()
    assert "+-20, now +18.0" in text and "+-2, now -1.0" in text  # urad, each axis its scale
    assert "FINISHED: stabilization error std 12.3 urad" in text
    status = {"rig_id": "x", "state": "fault", "fault": "az over-angle"}
    out = io.StringIO()
    Console(file=out, width=160).print(render(view, status))
    assert "FAULT: az over-angle" in out.getvalue()


def client(endpoint: str, user: str | None = None, password: str | None = None):
    conf = session_config(connect=endpoint)
    if user:
        conf.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password}))
    return zenoh.open(conf)


def _client_config(path, endpoint, user, password):
    text = (PROFILES / "zenoh" / "operator.json5").read_text()
    text = text.replace("tcp/127.0.0.1:7447", endpoint).replace(
        'user: "operator", password: "change-me-operator"',
        f'user: "{user}", password: "{password}"',
    )
    path.write_text(text)
    return path


def test_abort_needs_credentials_and_the_operator_role(tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    creds = tmp_path / "credentials.txt"
    creds.write_text("operator:op-pass\nviewer:view-pass\n")
    secure = (PROFILES / "zenoh" / "rig-secure.json5").read_text()
    secure = secure.replace("tcp/127.0.0.1:7447", endpoint).replace(
        "profiles/zenoh/credentials.example.txt", str(creds)
    )
    (tmp_path / "rig.json5").write_text(secure)
    rig = tmp_path / "rig.toml"
    rig.write_text(
        wall_clock_rig_text()
        + f'\n[telemetry]\nenabled = true\nrig_id = "sec"\nlisten = "{endpoint}"\n'
        f'config_file = "{tmp_path / "rig.json5"}"\nabort = true\n'
    )
    # the operator's abort ends the run: its duration only has to outlast the test's steps (on a
    # loaded 2-core VM start-up, three clients and two `hil abort` processes took over 20 s)
    run_long = "--axis az --profile yaw-1hz --duration 120 --realtime --no-fifo --log"
    proc = hil_process("run --rig", rig, run_long, tmp_path / "s.mcap", **PIPES)
    operator = client(endpoint, "operator", "op-pass")
    try:
        deadline = time.monotonic() + 60
        while query_status(operator, "sec", 0.5)["state"] != "running":
            assert time.monotonic() < deadline and proc.poll() is None, proc.stderr.read()
            time.sleep(0.2)
        for who in (None, ("viewer", "view-pass"), ("operator", "wrong-pass")):
            s = client(endpoint, *(who or ()))
            time.sleep(1.0)
            s.put("hil/sec/command/abort", b"abort")  # the old put: nothing listens
            replies = [r for r in s.get("hil/sec/command/abort", timeout=1.0) if r.ok]
            s.close()
            assert not replies, f"{who} got an answer"
            assert proc.poll() is None, f"{who} stopped the run"
        # hil abort with the viewer's credentials: not accepted, non-zero exit
        viewer = _client_config(tmp_path / "viewer.json5", endpoint, "viewer", "view-pass")
        res = subprocess.run(
            HIL + hil_argv("abort --rig-id sec --config", viewer, "--timeout 3"),
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert res.returncode == 2 and "not accepted" in res.stderr, res.stderr
        assert proc.poll() is None, proc.stderr.read()
        assert query_status(operator, "sec", 0.5)["state"] == "running"
        op = _client_config(tmp_path / "op.json5", endpoint, "operator", "op-pass")
        res = subprocess.run(
            [sys.executable, "-m", "hil.cli.main", "abort", "--rig-id", "sec", "--config", str(op)],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert res.returncode == 0 and "abort accepted" in res.stdout, res.stderr
        out, err = proc.communicate(timeout=60)
    finally:
        operator.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 3 and "abort requested over Zenoh" in err


def test_a_console_started_first_survives_a_rig_restart():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    got = []
    console = zenoh.open(session_config(connect=endpoint))  # before any rig exists
    console.declare_subscriber("hil/r/telemetry/loop", lambda s: got.append(s.payload.to_bytes()))
    try:
        for run in range(2):  # the rig starts, publishes, stops; then again
            rig = zenoh.open(session_config(listen=endpoint))
            pub = rig.declare_publisher("hil/r/telemetry/loop")
            time.sleep(1.5)  # the console's connect retry (<= 0.5 s) finds it
            for i in range(10):
                pub.put(f"{run}-{i}".encode())
            time.sleep(0.3)
            rig.close()
            assert len(got) == 10 * (run + 1)
            time.sleep(0.5)
    finally:
        console.close()


def _console_text(view, status) -> str:
    import io

    from rich.console import Console

    from hil.cli.monitor import render

    out = io.StringIO()
    Console(file=out, width=100).print(render(view, status))  # the 100 columns
    return " ".join(out.getvalue().split())  # the caption wraps


def _follow_until(view, session, rig_id, want, timeout_s=10.0):
    end = time.monotonic() + timeout_s
    shown = {}
    while time.monotonic() < end:
        shown = view.follow(query_status(session, rig_id, timeout_s=0.3))
        if want(shown):
            return shown
        time.sleep(0.05)
    raise AssertionError(f"the console never showed what was wanted: {shown}")


@pytest.mark.parametrize("first_end", ["fault", "stopped"])
def test_the_console_shows_each_run_alone_and_how_it_ended(first_end):
    """Two runs on one rig id, one console (real Zenoh sessions, the rig's own publisher): run 2
    shows nothing of run 1's end; after each run the console keeps its end state (fault and its
    reason, an operator's stop, or finished) while the rig is offline, until the next run."""
    import numpy as np

    from hil.cli.monitor import watch
    from hil.config.rigfile import TelemetrySpec
    from hil.record import layout as R
    from hil.record.telemetry import TelemetryPublisher

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cfg = TelemetrySpec(enabled=True, rig_id="two", listen=endpoint)
    session, view = watch("two", endpoint)
    reason = {"fault": "az over-angle 0.01 deg", "stopped": "stopped by the operator (SIGINT)"}
    try:
        pub = TelemetryPublisher(cfg, {"run_id": "run-1", "state": "running"}, 1000.0)
        time.sleep(1.0)  # the console's connect retry (<= 0.5 s) finds the rig
        pub.event("start")
        block = np.zeros((200, R.N_FIELDS))
        pub.publish(block)
        _follow_until(view, session, "two", lambda s: s.get("state") == "running")
        pub.close(first_end, reason[first_end], linger_s=0.0)
        shown = _follow_until(view, session, "two", lambda s: s.get("rig") == "offline")
        assert shown["state"] == first_end and shown["fault"] == reason[first_end], shown
        text = _console_text(view, shown)
        if first_end == "fault":
            assert "FAULT: az over-angle" in text and "offline" in text
        else:  # a stop the operator asked for is not a fault
            assert "STOPPED: stopped by the operator (SIGINT)" in text and "FAULT" not in text

        pub = TelemetryPublisher(cfg, {"run_id": "run-2", "state": "running"}, 1000.0)
        time.sleep(1.0)
        pub.event("start")
        pub.publish(block[:50])
        shown = _follow_until(
            view, session, "two", lambda s: s.get("run_id") == "run-2" and "rig" not in s
        )
        text = _console_text(view, shown)
        assert shown["state"] == "running" and not shown.get("fault")
        assert "FAULT" not in text and "STOPPED" not in text and "run-2" in text
        assert view.messages <= 5  # run 2's telemetry only (50 ticks: at most 5 samples)
        pub.close("finished", None, linger_s=0.0, result={"stabilization_std_urad": 4.5})
        shown = _follow_until(view, session, "two", lambda s: s.get("rig") == "offline")
        assert shown["state"] == "finished" and shown["run_id"] == "run-2"
        assert "FINISHED: stabilization error std 4.5 urad" in _console_text(view, shown)
    finally:
        session.close()

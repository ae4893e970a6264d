"""``hil bridge foxglove``: a rig's live Zenoh telemetry served as Foxglove WebSocket channels,
read by a client that speaks the protocol as foxglove-sdk documents it (``websockets``), and the
self-describing telemetry payload (its schema fetched from the rig over Zenoh)."""

from __future__ import annotations

import asyncio
import json
import re
import socket
import struct
import subprocess
import time

import numpy as np
import pytest
import zenoh
from click.testing import CliRunner

from hil.cli.main import main
from hil.record.mcap_read import read_run
from hil.record.telemetry import FIELDS, open_session
from tests.conftest import HIL, PIPES, free_port, hil_process, wall_clock_rig

websockets = pytest.importorskip("websockets")


def _dtype_from_ros2msg(text: str) -> np.dtype:
    """A decoder built from the advertised schema text alone (float32 members, in order)."""
    names = re.findall(r"^float32 (\w+)$", text, flags=re.M)
    assert names, text
    return np.dtype([(n, "<f4") for n in names])


async def _read_channel(url: str, topic: str, seconds: float, protocol: str = "foxglove.sdk.v1"):
    """Connect offering ``protocol``, subscribe to ``topic``, return (advertised channels,
    messages as (log_time, payload)) received over ``seconds`` after the first one."""
    end = time.monotonic() + 60  # the bridge's start-up (imports, Zenoh, the server)
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=[protocol])
            break
        except (OSError, EOFError, websockets.exceptions.WebSocketException):
            # not listening yet, or listening but not serving yet (a loaded machine: the
            # handshake meets a closed connection, EOF)
            assert time.monotonic() < end, f"no server at {url}"
            await asyncio.sleep(0.2)
    async with ws:
        assert ws.subprotocol == protocol
        channels, got, first = {}, [], None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                m = await asyncio.wait_for(ws.recv(), timeout=1.0)
            except asyncio.TimeoutError:
                continue
            if isinstance(m, str):
                d = json.loads(m)
                if d["op"] == "advertise":
                    for c in d["channels"]:
                        channels[c["topic"]] = c
                        if c["topic"] == topic:
                            sub = {
                                "op": "subscribe",
                                "subscriptions": [{"id": 1, "channelId": c["id"]}],
                            }
                            await ws.send(json.dumps(sub))
                continue
            assert m[0] == 1  # opcode: message data
            sub_id, log_time = struct.unpack_from("<IQ", m, 1)
            assert sub_id == 1
            got.append((log_time, m[13:]))
            first = first or time.monotonic()
            if time.monotonic() - first >= seconds:
                break
        return channels, got, time.monotonic() - (first or time.monotonic())


@pytest.mark.realtime
@pytest.mark.parametrize("protocol", ["foxglove.sdk.v1", "foxglove.websocket.v1"])
def test_a_foxglove_client_sees_the_run_live(tmp_path, protocol):
    """Either subprotocol name: the SDK's, and its former one that older Foxglove releases and
    PlotJuggler offer (refused with HTTP 400 by the SDK alone)."""
    port, ws_port = free_port(), free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    rig = wall_clock_rig(
        tmp_path, f'\n[telemetry]\nenabled = true\nrig_id = "fx"\nlisten = "{endpoint}"\n'
    )
    bridge = hil_process(
        "bridge foxglove --rig-id fx --connect",
        endpoint,
        "--port",
        ws_port,
        "--duration 60",
        **PIPES,
    )
    run = hil_process(
        "run --rig",
        rig,
        "--axis az --profile yaw-1hz --duration 40 --realtime --no-fifo --log",
        tmp_path / "fx.mcap",
        **PIPES,
    )
    try:
        channels, got, span = asyncio.run(
            _read_channel(f"ws://127.0.0.1:{ws_port}", "/hil/telemetry", 2.0, protocol)
        )
    finally:
        # the run lasts long enough for a bridge that starts slowly on a loaded machine (its
        # imports and Zenoh took >8 s beside two CPU hogs); once the client has its samples
        # the operator stops it: the safe stop, exit 3, its log complete
        run.terminate()
        run.wait(timeout=120)
        bridge.terminate()
        out, err = bridge.communicate(timeout=30)
    assert run.returncode == 3, run.stderr.read()
    assert bridge.returncode == 0, err  # SIGTERM: the flag, then one line and exit 0
    assert "bridge stopped" in err and "Traceback" not in err
    assert {"/hil/telemetry", "/hil/status", "/hil/events"} <= set(channels)
    tel = channels["/hil/telemetry"]
    assert (tel["encoding"], tel["schemaEncoding"]) == ("cdr", "ros2msg")
    assert tel["schemaName"] == "hil_msgs/msg/TelemetrySample"
    assert channels["/hil/events"]["schemaName"] == "foxglove.Log"
    dt = _dtype_from_ros2msg(tel["schema"])
    assert dt.names == FIELDS
    rate = len(got) / span
    assert rate >= 5.0, (len(got), span)  # the acceptance floor; 100 samples/s are sent
    samples = np.array([np.frombuffer(p[4:], dtype=dt)[0] for _t, p in got])
    assert all(p[:4] == b"\x00\x01\x00\x00" for _t, p in got)  # CDR, little-endian
    t = samples["t"].astype(float)
    assert np.all(np.diff(t) > 0) and 0.0 < t[0] < 12.0  # run time, s
    # what the console sees is what the run logged, tick for tick (the live sample is the
    # log's float32; a bound on the error itself would depend on when the client joined: the
    # profile's start transient peaks near 1.4 mrad, then it settles under 0.2 mrad)
    logged = read_run(tmp_path / "fx.mcap")[0]["/hil/tick"]
    at = np.searchsorted(logged["t"], t - 5e-4)
    assert np.allclose(logged["t"][at], t, atol=5e-4)
    for name in ("az_stabilization_error", "az_rate_fused", "az_torque"):
        assert np.array_equal(logged[name][at].astype(np.float32), samples[name]), name
    assert np.abs(samples["az_stabilization_error"]).max() > 1e-7  # a live axis, rad
    assert set(np.unique(samples["status"])) <= {0.0}
    log_s = np.array([lt for lt, _p in got]) * 1e-9  # Unix times, spaced as the run times
    assert abs(log_s[-1] - time.time()) < 60
    assert np.allclose(np.diff(log_s), np.diff(t), atol=1e-4)


def test_the_bridge_refuses_a_non_loopback_bind_unless_allowed():
    res = CliRunner().invoke(main, ["bridge", "foxglove", "--host", "0.0.0.0", "--port", "0"])
    assert res.exit_code == 2 and "loopback only" in res.output
    assert "Traceback" not in res.output
    res = CliRunner().invoke(
        main, ["bridge", "foxglove", "--host", "10.1.2.3", "--port", "0", "--json"]
    )
    assert res.exit_code == 2


def test_the_bridge_with_allow_remote_binds_where_told():
    port = free_port()
    proc = hil_process(
        "bridge foxglove --rig-id nobody --connect",
        f"tcp/127.0.0.1:{free_port()}",
        "--host 0.0.0.0 --allow-remote --port",
        port,
        "--duration 3",
        **PIPES,
    )
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert f"ws://0.0.0.0:{port}" in err


def test_a_taken_port_is_one_line_and_exit_2():
    holder = socket.socket()
    holder.bind(("127.0.0.1", 0))
    holder.listen()
    try:
        port = holder.getsockname()[1]
        proc = subprocess.run(
            HIL + ["bridge", "foxglove", "--port", str(port), "--duration", "1"],
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        holder.close()
    assert proc.returncode == 2, proc.stderr
    assert "cannot serve" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.realtime
def test_the_telemetry_schema_is_fetched_from_the_rig_and_decodes_its_payloads(tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    rig = wall_clock_rig(
        tmp_path, f'\n[telemetry]\nenabled = true\nrig_id = "sch"\nlisten = "{endpoint}"\n'
    )
    session = open_session(endpoint)
    payloads, encodings = [], []

    def keep(sample):
        payloads.append(sample.payload.to_bytes())
        encodings.append(str(sample.encoding))

    session.declare_subscriber("hil/sch/telemetry/loop", keep)
    run = hil_process(
        "run --rig",
        rig,
        "--axis el --profile pitch-1hz --duration 4 --realtime --no-fifo --log",
        tmp_path / "s.mcap",
        **PIPES,
    )
    schema = None
    try:
        deadline = time.monotonic() + 60
        while schema is None and time.monotonic() < deadline:
            for r in session.get("hil/sch/schema/telemetry/loop", timeout=0.5):
                if r.ok is not None:
                    schema = json.loads(r.ok.payload.to_bytes())
            time.sleep(0.1)
        while len(payloads) < 5 and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        run.wait(timeout=120)
        session.close()
    assert run.returncode == 0, run.stderr.read()
    assert schema and schema["name"] == "hil_msgs/msg/TelemetryBatch"
    assert (schema["encoding"], schema["message_encoding"]) == ("ros2msg", "cdr")
    assert encodings[0] == "application/cdr;hil_msgs/msg/TelemetryBatch"
    # decoded from the schema text alone: CDR header, uint32 seq, uint32 length, samples
    sample_text = schema["schema"].split("MSG: hil_msgs/TelemetrySample\n")[1]
    dt = _dtype_from_ros2msg(sample_text)
    seqs = []
    logged = read_run(tmp_path / "s.mcap")[0]["/hil/tick"]
    for p in payloads[:5]:
        assert p[:4] == b"\x00\x01\x00\x00"
        seq, n = struct.unpack_from("<II", p, 4)
        rows = np.frombuffer(p, dtype=dt, count=n, offset=12)
        assert n == 10 and len(p) == 12 + n * dt.itemsize
        # the decoded samples are the run's own ticks (an error bound would depend on when the
        # subscriber joined: the profile's start transient passes 1 mrad)
        at = np.searchsorted(logged["t"], rows["t"].astype(float) - 5e-4)
        assert np.allclose(logged["t"][at], rows["t"], atol=5e-4)
        err = logged["el_stabilization_error"][at].astype(np.float32)
        assert np.array_equal(err, rows["el_stabilization_error"])
        seqs.append(seq)
    assert seqs == list(range(seqs[0], seqs[0] + 5))
    assert zenoh  # the subscriber above is a plain Zenoh session, no hil decoder


def test_the_live_layout_plots_what_the_bridge_serves():
    from hil.record.foxglove_bridge import EVENTS_TOPIC, STATUS_TOPIC, TELEMETRY_TOPIC
    from tests.conftest import ROOT

    layout = json.loads((ROOT / "tools" / "foxglove-live-layout.json").read_text())
    panels = dict(layout["configById"])
    assert panels.pop("RosOut!events")["topicToRender"] == EVENTS_TOPIC
    assert panels.pop("RawMessages!status")["topicPath"] == STATUS_TOPIC
    assert panels
    for panel in panels.values():
        for path in panel["paths"]:
            topic, field = path["value"].rsplit(".", 1)
            assert topic == TELEMETRY_TOPIC and field in FIELDS, path

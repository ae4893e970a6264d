"""A rig's live Zenoh telemetry, status and events served as Foxglove WebSocket channels
(``foxglove-sdk``'s server), so Foxglove's "Open connection" shows a run live. Clients may
offer the subprotocol ``foxglove.sdk.v1`` or its former name ``foxglove.websocket.v1`` (older
Foxglove, PlotJuggler): :mod:`hil.record.ws_subprotocol`.

Channels (what ``tools/foxglove-live-layout.json`` plots):

- ``/hil/telemetry``: one ``hil_msgs/msg/TelemetrySample`` (ros2msg, CDR) per decimated tick
  sample of the rig's ``telemetry/loop`` batches; the bytes are the batch's own, cut per sample;
- ``/hil/status``: the rig's status queryable (JSON), polled every ``status_period_s``;
- ``/hil/events``: the rig's run events as ``foxglove.Log`` (JSON), as in the run log.

Log times are Unix nanoseconds: a sample's is the run time it carries plus one offset per run
(the bridge's clock minus the run time of the first sample it saw), so the samples of a run
keep their spacing and Foxglove's clock shows the time of day.
"""

from __future__ import annotations

import json
import threading
import time

from hil.record.mcap_write import FOXGLOVE_LOG_SCHEMA, foxglove_log
from hil.record.ws_subprotocol import SubprotocolFront
from hil.record.telemetry import (
    CDR_LE,
    HEADER,
    SAMPLE_DTYPE,
    SAMPLE_NAME,
    SAMPLE_SCHEMA,
    decode,
    open_session,
    query_status,
)

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
TELEMETRY_TOPIC, STATUS_TOPIC, EVENTS_TOPIC = "/hil/telemetry", "/hil/status", "/hil/events"
STATUS_SCHEMA = {
    "title": "hil.Status",
    "type": "object",
    "properties": {
        "rig_id": {"type": "string"},
        "state": {"type": "string"},
        "alive": {"type": "boolean"},
        "run_id": {"type": ["string", "null"]},
        "controller": {"type": "string"},
        "profile": {"type": "string"},
        "axis": {"type": "string"},
        "elapsed_s": {"type": "number"},
        "ticks": {"type": "integer"},
        "fault": {"type": ["string", "null"]},
    },
}
_LEVEL = {"fault": "error"}  # the rig's other events (start, finished) are info


def refuse_non_loopback(host: str, allow_remote: bool) -> None:
    """ValueError for a bind address off this machine unless the operator allowed it."""
    if host not in LOOPBACK_HOSTS and not allow_remote:
        raise ValueError(
            f"--host {host}: the bridge binds loopback only ({', '.join(LOOPBACK_HOSTS)}); "
            "--allow-remote serves it to other machines (unauthenticated: your network's call)"
        )


def log_message(event: dict, unix_ns: int) -> dict:
    """A rig event (``{event, run_id, reason, ...}``) as a foxglove.Log message."""
    kind = str(event.get("event", "event"))
    text = kind
    if event.get("reason"):
        text += f": {event['reason']}"
    elif event.get("result"):
        text += f": {json.dumps(event['result'])}"
    return foxglove_log(unix_ns, _LEVEL.get(kind, "info"), text, f"hil/{event.get('run_id', '')}")


class FoxgloveBridge:
    """Zenoh subscriber on one rig's keys, Foxglove WebSocket server on ``host:port``."""

    def __init__(
        self,
        rig_id: str,
        connect: str,
        host: str = "127.0.0.1",
        port: int = 8765,
        config_file=None,
        allow_remote: bool = False,
        status_period_s: float = 0.5,
    ) -> None:
        import foxglove
        from foxglove import Channel, Schema

        refuse_non_loopback(host, allow_remote)
        self.rig_id = rig_id
        self.status_period_s = status_period_s
        self.samples = 0
        self.events = 0
        self._offset_ns: int | None = None
        self._seq: int | None = None
        self._lock = threading.Lock()
        self.session = open_session(connect, config_file)
        try:
            # the SDK on an ephemeral loopback port, the public one through the front that also
            # accepts the protocol's former name (hil.record.ws_subprotocol)
            self.server = foxglove.start_server(name=f"hil {rig_id}", host="127.0.0.1", port=0)
        except Exception as exc:  # noqa: BLE001 - the server's bind error
            self.session.close()
            raise OSError(f"cannot serve on {host}:{port}: {exc}") from None
        try:
            self.front = SubprotocolFront(host, port, self.server.port)
        except OSError as exc:  # the port taken, an address not on this machine
            self.server.stop()
            self.session.close()
            raise OSError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
        self.port = self.front.port
        schema = Schema(name=SAMPLE_NAME, encoding="ros2msg", data=SAMPLE_SCHEMA.encode())
        self._telemetry = Channel(TELEMETRY_TOPIC, schema=schema, message_encoding="cdr")
        self._status = Channel(STATUS_TOPIC, schema=STATUS_SCHEMA)
        log_schema = Schema(
            name="foxglove.Log",
            encoding="jsonschema",
            data=json.dumps(FOXGLOVE_LOG_SCHEMA).encode(),
        )
        self._events = Channel(EVENTS_TOPIC, schema=log_schema, message_encoding="json")
        prefix = f"hil/{rig_id}"
        self._subs = [
            self.session.declare_subscriber(f"{prefix}/telemetry/loop", self._on_telemetry),
            self.session.declare_subscriber(f"{prefix}/events", self._on_event),
        ]

    def _on_telemetry(self, sample) -> None:
        payload = sample.payload.to_bytes()
        seq, rows = decode(payload)
        now = time.time_ns()
        with self._lock:
            if self._seq is None or seq < self._seq:  # a new run: its own time offset
                self._offset_ns = now - int(float(rows["t"][0]) * 1e9) if len(rows) else now
            self._seq = seq
            offset = self._offset_ns or 0
        size = SAMPLE_DTYPE.itemsize
        for i in range(len(rows)):
            body = payload[HEADER.size + i * size : HEADER.size + (i + 1) * size]
            self._telemetry.log(CDR_LE + body, log_time=offset + int(float(rows["t"][i]) * 1e9))
        self.samples += len(rows)

    def _on_event(self, sample) -> None:
        now = time.time_ns()
        event = json.loads(sample.payload.to_bytes())
        self._events.log(log_message(event, now), log_time=now)
        self.events += 1

    def poll_status(self) -> dict:
        """One status query, published on ``/hil/status``."""
        status = query_status(self.session, self.rig_id, timeout_s=self.status_period_s)
        self._status.log(status, log_time=time.time_ns())
        return status

    def serve(self, should_stop, duration_s: float | None = None) -> None:
        """Poll the status until ``should_stop()`` or ``duration_s``."""
        end = None if duration_s is None else time.monotonic() + duration_s
        while not should_stop() and (end is None or time.monotonic() < end):
            t0 = time.monotonic()
            self.poll_status()
            time.sleep(max(0.0, self.status_period_s - (time.monotonic() - t0)))

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self.session.close()
        for ch in (self._telemetry, self._status, self._events):
            ch.close()
        self.front.close()
        self.server.stop()

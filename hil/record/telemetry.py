"""Live telemetry over Zenoh: loopback-only session configs, the decimated payload, and the
publisher that runs in the recorder process (never on the loop's path).

Key space (``<rig>`` is ``telemetry.rig_id``):

- ``hil/<rig>/telemetry/loop``: decimated tick samples (``rate_hz``, default 100 Hz), ``batch``
  samples per message (default 10: 10 messages/s of 744 bytes), congestion control DROP;
- ``hil/<rig>/status``: queryable, JSON {state, run_id, pid, host, controller, profile, axis,
  elapsed_s, ticks, fault} (pid and host: the rig's identity, so a stand-in is visible);
- ``hil/<rig>/alive``: liveliness token while a run is live;
- ``hil/<rig>/events``: JSON run events {event: start | finished | fault | stopped, run_id, t,
  reason} (stopped: the operator asked: a signal, Ctrl-C, the abort command);
- ``hil/<rig>/command/abort``: the only remote command (go to the safe state), a queryable
  declared only when ``telemetry.abort`` is on, which needs a config file with authentication
  and access control; otherwise nothing answers on command keys. The rig replies
  ``{"accepted": true, "state": "stopping", run_id, pid, host}`` once the loop's abort flag is
  set, so ``hil abort`` reports success only when the rig confirmed it.

- ``hil/<rig>/schema/telemetry/loop``: queryable, JSON {name, encoding, schema, message_encoding,
  fields}: the payload's schema, so a subscriber that does not know this package can decode it.

Payload of ``telemetry/loop``: one CDR message (little-endian, Zenoh encoding
``application/cdr;hil_msgs/msg/TelemetryBatch``) of the ros2msg schema :data:`BATCH_SCHEMA`:
the 4-byte CDR header, uint32 sequence number, uint32 N, then N samples of float32 in the order
of :data:`FIELDS` (SI: s, rad, rad/s, rad/s^2, N m, V; lateness and compute in us). The same
schema family as the log's ``/hil/tick``; the Foxglove bridge forwards each sample as one
``hil_msgs/msg/TelemetrySample`` message (:data:`SAMPLE_SCHEMA`).
"""

from __future__ import annotations

import json
import re
import struct
import time
from pathlib import Path

import numpy as np

from hil.record import layout as R

FIELDS = (
    "t",
    "az_stabilization_error",
    "el_stabilization_error",
    "az_rate_fused",
    "el_rate_fused",
    "az_accel_fused",
    "el_accel_fused",
    "az_torque",
    "el_torque",
    "az_command_v",
    "el_command_v",
    "az_controller_mode",
    "el_controller_mode",
    "lateness_us",
    "compute_us",
    "status",
)
_TIMING = {"lateness_us": 1, "compute_us": 2}  # columns of the timing rows (hil.record.layout)
_TICK_AT = np.array([i for i, f in enumerate(FIELDS) if f not in _TIMING])
_TICK_COLS = np.array([R.INDEX[f] for f in FIELDS if f not in _TIMING])
_TIMING_AT = np.array([FIELDS.index(f) for f in _TIMING])
_TIMING_COLS = np.array(list(_TIMING.values()))
CDR_LE = b"\x00\x01\x00\x00"
HEADER = struct.Struct("<4sII")
"""CDR header, sequence number, number of samples."""
SAMPLE_NAME, BATCH_NAME = "hil_msgs/msg/TelemetrySample", "hil_msgs/msg/TelemetryBatch"
SAMPLE_SCHEMA = "".join(f"float32 {f}\n" for f in FIELDS)
"""ros2msg text of one sample (every field float32; status and modes are small integers)."""
BATCH_SCHEMA = (
    "uint32 seq\n"
    "hil_msgs/TelemetrySample[] samples\n"
    "================================================================================\n"
    "MSG: hil_msgs/TelemetrySample\n" + SAMPLE_SCHEMA
)
"""ros2msg text of one Zenoh telemetry payload (CDR: float32 members need no padding after the
two uint32, so the samples are one packed float32 block)."""
LOOPBACK = "tcp/127.0.0.1"
RIG_ID_PATTERN = r"^[A-Za-z0-9_\-]+$"
"""A rig id: one chunk of a Zenoh key expression (``hil/<rig>/...``), so none of ``/ * $ ? #``."""
_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream|unixpipe)/(.+)$")


def check_rig_id(rig_id: str) -> str:
    """``rig_id``, or ValueError naming the allowed characters."""
    if not re.fullmatch(RIG_ID_PATTERN, rig_id):
        raise ValueError(
            f"rig id {rig_id!r}: allowed letters, digits, '_' and '-' (one key chunk of hil/<rig>/...)"
        )
    return rig_id


def check_endpoint(endpoint: str, config_file=None) -> str:
    """``endpoint``, or ValueError: ``tcp/127.0.0.1:PORT`` (1-65535) without a config file; with
    one, any ``PROTOCOL/ADDRESS`` Zenoh knows, a tcp/udp address as ``HOST:PORT``."""
    m = _ENDPOINT.match(endpoint)
    host, _, port = (m.group(2) if m else "").rpartition(":")
    port_ok = port.isdigit() and 1 <= int(port) <= 65535
    if config_file is None:
        if not (endpoint.startswith(LOOPBACK + ":") and port_ok):
            raise ValueError(
                f"endpoint {endpoint!r}: allowed {LOOPBACK}:PORT (loopback, PORT 1-65535) "
                "unless a config file is given"
            )
    elif not m or (m.group(1) in ("tcp", "udp") and (not host or not port_ok)):
        raise ValueError(
            f"endpoint {endpoint!r}: allowed PROTOCOL/ADDRESS (tcp/HOST:PORT, PORT 1-65535)"
        )
    return endpoint


def schema_description() -> dict:
    """What ``hil/<rig>/schema/telemetry/loop`` answers."""
    return {
        "name": BATCH_NAME,
        "encoding": "ros2msg",
        "schema": BATCH_SCHEMA,
        "message_encoding": "cdr",
        "fields": list(FIELDS),
    }


def session_config(
    listen: str | None = None, connect: str | None = None, config_file: str | Path | None = None
):
    """A Zenoh peer config: multicast and gossip scouting off, endpoints on loopback only, no
    shared memory;
    a user's config file replaces all of it (it is theirs to open up)."""
    import zenoh

    if config_file:
        try:
            return zenoh.Config.from_file(str(config_file))
        except Exception as exc:  # noqa: BLE001 - zenoh's ZError: a parse or schema error
            detail = " ".join(str(exc).split())[:300]
            raise ValueError(f"{config_file}: not a usable Zenoh config ({detail})") from None
    for ep in (listen, connect):
        if ep is not None:
            check_endpoint(ep)
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "false")
    # no shared-memory transport: the payloads are small (it is slower for them here), and
    # each session left a segment in /dev/shm behind, even after it closed
    c.insert_json5("transport/shared_memory/enabled", "false")
    c.insert_json5("listen/endpoints", json.dumps([listen] if listen else []))
    c.insert_json5("connect/endpoints", json.dumps([connect] if connect else []))
    if connect:  # a console started before the rig finds it within ~0.2 s of its listening
        c.insert_json5(
            "connect/retry",
            '{"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}',
        )
    return c


class TelemetryPacker:
    """Decimates record blocks to ``rate_hz`` and packs ``batch`` samples per payload."""

    def __init__(self, loop_rate_hz: float, rate_hz: float, batch: int) -> None:
        self.every = max(1, int(round(loop_rate_hz / rate_hz)))
        self.batch = batch
        self._buf = np.zeros((batch, len(FIELDS)), dtype="<f4")
        self._n = 0
        self._phase = 0
        self.seq = 0
        self.samples = 0

    def pack(self, block: np.ndarray, timing: np.ndarray | None = None) -> list[bytes]:
        """Payloads completed by these tick rows; ``timing``: their timing rows (t, lateness,
        compute; fewer rows or None: NaN for the rest)."""
        out = []
        start = (-self._phase) % self.every
        idx = range(start, block.shape[0], self.every)
        self._phase = (self._phase + block.shape[0]) % self.every
        nt = 0 if timing is None else timing.shape[0]
        for k in idx:
            sample = self._buf[self._n]
            sample[_TICK_AT] = block[k, _TICK_COLS]
            sample[_TIMING_AT] = (
                timing[k, _TIMING_COLS] if timing is not None and k < nt else np.nan
            )
            self._n += 1
            self.samples += 1
            if self._n == self.batch:
                out.append(self._payload())
        return out

    def flush(self) -> list[bytes]:
        return [self._payload()] if self._n else []

    def _payload(self) -> bytes:
        head = HEADER.pack(CDR_LE, self.seq & 0xFFFFFFFF, self._n)
        body = self._buf[: self._n].tobytes()
        self.seq += 1
        self._n = 0
        return head + body


def decode(payload: bytes) -> tuple[int, np.ndarray]:
    """(sequence number, structured array of the samples) of one telemetry payload."""
    if len(payload) < HEADER.size:
        raise ValueError(f"not a {BATCH_NAME} payload ({len(payload)} bytes)")
    cdr, seq, n = HEADER.unpack_from(payload)
    if cdr != CDR_LE or len(payload) != HEADER.size + n * SAMPLE_DTYPE.itemsize:
        raise ValueError(f"not a {BATCH_NAME} payload (header {cdr!r}, {len(payload)} bytes)")
    return seq, np.frombuffer(payload, dtype=SAMPLE_DTYPE, count=n, offset=HEADER.size)


SAMPLE_DTYPE = np.dtype([(f, "<f4") for f in FIELDS])


def open_session(connect: str | None, config_file=None):
    """A client session to a rig's endpoint (loopback unless ``config_file`` says otherwise)."""
    return open_zenoh(session_config(connect=connect, config_file=config_file), config_file)


def open_zenoh(config, config_file=None):
    """``zenoh.open(config)``; a config that parses but cannot open a session (a missing
    credentials dictionary, a bad endpoint, a taken port) is ValueError naming the file."""
    import zenoh

    try:
        return zenoh.open(config)
    except Exception as exc:  # noqa: BLE001 - zenoh's ZError, with the Rust source location
        detail = " ".join(str(exc).split())
        detail = re.sub(r"\s*at /\S+\.rs:\d+\.?", "", detail)[:300]
        where = f"{config_file}: " if config_file else ""
        raise ValueError(f"{where}Zenoh could not open a session ({detail})") from None


def query_status(session, rig_id: str, timeout_s: float = 2.0) -> dict:
    """The rig's status queryable and liveliness token (``state: offline`` when none answers)."""
    status = None
    for reply in session.get(f"hil/{rig_id}/status", timeout=timeout_s):
        if reply.ok is not None:
            status = json.loads(reply.ok.payload.to_bytes())
            break
    alive = any(
        r.ok is not None for r in session.liveliness().get(f"hil/{rig_id}/alive", timeout=timeout_s)
    )
    if status is None:
        return {"rig_id": rig_id, "state": "offline", "alive": alive}
    return status | {"rig_id": rig_id, "alive": alive}


class TelemetryPublisher:
    """The rig's Zenoh side: telemetry, status queryable, liveliness token, run events."""

    def __init__(self, cfg, status: dict, loop_rate_hz: float, on_abort=None) -> None:
        import zenoh

        self.zenoh = zenoh
        self.prefix = f"hil/{cfg.rig_id}"
        self.session = open_zenoh(
            session_config(listen=cfg.listen, config_file=cfg.config_file), cfg.config_file
        )
        self.status = dict(status)
        self.packer = TelemetryPacker(loop_rate_hz, cfg.rate_hz, cfg.batch)
        self._pub = self.session.declare_publisher(
            f"{self.prefix}/telemetry/loop",
            congestion_control=zenoh.CongestionControl.DROP,
            encoding=zenoh.Encoding.APPLICATION_CDR.with_schema(BATCH_NAME),
        )
        self._schema = self.session.declare_queryable(
            f"{self.prefix}/schema/telemetry/loop",
            lambda q: q.reply(q.key_expr, json.dumps(schema_description())),
        )
        self._events = self.session.declare_publisher(
            f"{self.prefix}/events", congestion_control=zenoh.CongestionControl.DROP
        )
        self._queryable = self.session.declare_queryable(f"{self.prefix}/status", self._answer)
        self._token = self.session.liveliness().declare_token(f"{self.prefix}/alive")
        self.loop_rate_hz = loop_rate_hz
        self._abort = None
        self._on_abort = on_abort
        if cfg.abort and on_abort is not None:  # the only remote command; off by default
            self._abort = self.session.declare_queryable(
                f"{self.prefix}/command/abort", self._abort_query
            )

    def _answer(self, query) -> None:
        query.reply(query.key_expr, json.dumps(self.status))

    def _abort_query(self, query) -> None:
        """The abort command is a query, so the sender learns that it was accepted: the reply
        comes after the flag the loop reads on its next tick is set (access control decides
        who may send the query; nobody else gets a reply)."""
        self._on_abort()
        query.reply(
            query.key_expr,
            json.dumps(
                {
                    "accepted": True,
                    "state": "stopping",
                    "run_id": self.status.get("run_id"),
                    "pid": self.status.get("pid"),
                    "host": self.status.get("host"),
                }
            ),
        )

    def event(self, kind: str, **info) -> None:
        self._events.put(json.dumps({"event": kind, "run_id": self.status.get("run_id")} | info))

    def publish(self, block: np.ndarray, timing: np.ndarray | None = None) -> None:
        for payload in self.packer.pack(block, timing):
            self._pub.put(payload)
        if block.shape[0]:
            self.status["ticks"] = self.status.get("ticks", 0) + int(block.shape[0])
            self.status["elapsed_s"] = self.status["ticks"] / self.loop_rate_hz

    def close(self, state: str, fault: str | None = None, linger_s: float = 0.0, **final) -> None:
        """The run's last state (``finished`` or ``fault`` with its reason, and ``final``
        fields such as the result) on the status queryable and as an event; the session stays
        open ``linger_s`` more, so a console that asks after the run still learns how it ended."""
        for payload in self.packer.flush():
            self._pub.put(payload)
        self.status |= {"state": state, "fault": fault} | final
        self.event(state, reason=fault, **final)
        if linger_s > 0:
            time.sleep(linger_s)
        self._token.undeclare()
        self.session.close()

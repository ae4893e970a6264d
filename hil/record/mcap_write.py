"""The MCAP run log: a consumer of the per-tick record stream (one message per tick).

One message per tick on ``/hil/tick`` (every field of the record) and one on ``/hil/timing``
(the tick's time, lateness and compute time: what this machine measured, kept apart so that the
tick messages of the same seed are byte-identical). Messages are ros2msg schemas
with CDR payloads (Foxglove plots them; encoding a whole block is
one numpy structured-array copy, ~50x cheaper than JSON). Run metadata (rig file text, profile,
controller, seed, package version, start time) is an MCAP metadata record named ``run``.
Message log times are the rig's clock: run time on the software plant's virtual clock (so the
same seed gives byte-identical payloads and times), Unix time (the wall-clock time of arming plus
the run time) on a wall-clock run, so a viewer shows the time of day; the run metadata's
``log_times`` says which. The messages' own ``t`` is run time in both.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from hil import __version__
from hil.record import layout as R
from hil.record.mcap_chunks import MESSAGE_HEADER, BlockWriter, message_header

CDR_LE_HEADER = b"\x00\x01\x00\x00"
_ARRAY = re.compile(r"^(\w+)\[(\d+)\]$")


def _message_fields(
    fields: tuple[str, ...], index: dict[str, int]
) -> list[tuple[str, str, int, list[int]]]:
    """Group ``x[i]`` names into arrays: (name, ros2 type, length (0 = scalar), record columns)."""
    out: list[tuple[str, str, int, list[int]]] = []
    for f in fields:
        m = _ARRAY.match(f)
        base = m.group(1) if m else f
        if f in R.INT_FIELDS:
            typ = "int64"
        elif f == "status":
            typ = "uint32"
        else:
            typ = "float64"
        col = index[f]
        if m and out and out[-1][0] == base:
            name, t, n, cols = out[-1]
            out[-1] = (name, t, n + 1, cols + [col])
        else:
            out.append((base, typ, 1 if m else 0, [col]))
    return out


_NUMPY = {"float64": "<f8", "int64": "<i8", "uint32": "<u4"}


class TopicEncoder:
    """ros2msg schema text and a CDR encoder for one topic of the record."""

    def __init__(
        self, topic: str, fields: tuple[str, ...], index: dict[str, int] = R.INDEX
    ) -> None:
        """``index``: each field's column in the rows this topic is encoded from."""
        self.topic = topic
        self.schema_name = "hil_msgs/msg/" + "".join(
            p.capitalize() for p in re.split(r"[/_]", topic) if p
        )
        spec = _message_fields(fields, index)
        lines = []
        dtype: list[tuple] = [("_cdr", "V4")]
        self._columns: list[tuple[str, list[int], str]] = []
        for name, typ, n, cols in spec:
            lines.append(f"{typ}[{n}] {name}" if n else f"{typ} {name}")
            dtype.append((name, _NUMPY[typ], (n,)) if n else (name, _NUMPY[typ]))
            self._columns.append((name, cols, typ))
        # CDR aligns each primitive to its size from the payload start; 8-byte fields come first
        # and the only 4-byte field (status) last, so the packed layout is the aligned one.
        self.schema_text = "\n".join(lines) + "\n"
        self.dtype = np.dtype(dtype)
        self.record_dtype = np.dtype(MESSAGE_HEADER + dtype)
        self._runs_of: dict[np.dtype, list[tuple[int, int, int]]] = {}
        """An MCAP Message record a tick: the record's header, then this message's bytes."""

    def encode(self, block: np.ndarray) -> bytes:
        msgs = np.zeros(block.shape[0], dtype=self.dtype)
        self._fill(msgs, block)
        return msgs.tobytes()

    def _runs(self, dtype: np.dtype) -> list[tuple[int, int, int]]:
        """The float64 fields as runs of (byte offset in ``dtype``, first column, columns):
        fields that follow each other in the message and in the row are one byte copy."""
        runs: list[list[int]] = []
        for name, cols, typ in self._columns:
            if typ != "float64":
                continue
            fields = dtype.fields
            assert fields is not None  # a structured dtype
            off = fields[name][1]
            for j, c in enumerate(cols):
                o = off + 8 * j
                last = runs[-1] if runs else None
                if last and last[0] + 8 * last[2] == o and last[1] + last[2] == c:
                    last[2] += 1
                else:
                    runs.append([o, c, 1])
        return [(o, c, k) for o, c, k in runs]

    def _fill(self, msgs: np.ndarray, block: np.ndarray) -> None:
        runs = self._runs_of.get(msgs.dtype)
        if runs is None:
            runs = self._runs_of.setdefault(msgs.dtype, self._runs(msgs.dtype))
        msgs["_cdr"] = np.frombuffer(CDR_LE_HEADER, dtype="V4")[0]
        raw = msgs.view(np.uint8).reshape(msgs.shape[0], msgs.dtype.itemsize)
        for off, c0, k in runs:  # the doubles' bytes as they are in the row
            raw[:, off : off + 8 * k] = block[:, c0 : c0 + k].view(np.uint8)
        for name, cols, typ in self._columns:
            if typ != "float64":
                data = block[:, cols] if len(cols) > 1 else block[:, cols[0]]
                msgs[name] = np.rint(data).astype(_NUMPY[typ])

    def records(self, block: np.ndarray, channel: int, times: np.ndarray, seq0: int) -> np.ndarray:
        """The block's rows as MCAP Message records (:attr:`record_dtype`) on ``channel``, log
        and publish time ``times`` (ns), sequences from ``seq0``: encoded in place, one copy."""
        rec = np.empty(block.shape[0], dtype=self.record_dtype)
        message_header(rec, channel, times, seq0, self.dtype.itemsize)
        self._fill(rec, block)
        return rec


def tick_encoder(with_truth: bool) -> TopicEncoder:
    enc = TopicEncoder(R.TICK_TOPIC, R.TICK_FIELDS if with_truth else R.TICK_FIELDS_NO_TRUTH)
    enc.schema_name = "hil_msgs/msg/Tick" if with_truth else "hil_msgs/msg/TickNoTruth"
    return enc


def timing_encoder() -> TopicEncoder:
    """``/hil/timing``: t, lateness_us, compute_us of every tick (hil_msgs/msg/Timing)."""
    enc = TopicEncoder(
        R.TIMING_TOPIC, R.TIMING_FIELDS, {f: i for i, f in enumerate(R.TIMING_FIELDS)}
    )
    enc.schema_name = "hil_msgs/msg/Timing"
    return enc


FOXGLOVE_LOG_SCHEMA = {
    "title": "foxglove.Log",
    "description": "A log message (Foxglove's Log schema): a run event on the timeline",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer"},
    },
}
"""foxglove.Log as a JSON schema (Foxglove's Log panel shows any channel of that schema name)."""

LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}


def foxglove_log(t_ns: int, level: str, message: str, name: str = "hil") -> dict:
    """One foxglove.Log message at ``t_ns`` (the log and the live bridge write the same)."""
    return {
        "timestamp": {"sec": t_ns // 10**9, "nsec": t_ns % 10**9},
        "level": LOG_LEVELS.get(level, 2),
        "message": message,
        "name": name,
        "file": "",
        "line": 0,
    }


def events_metadata(events: list[dict]) -> dict[str, str]:
    """The run's events as the ``events`` metadata record: ``{"0000": "t=1.234 s az: ..."}``."""
    return {
        f"{i:04d}": f"t={float(e['t']):.3f} s "
        + (f"{e['axis']}: " if e.get("axis") else "")
        + str(e["message"])
        for i, e in enumerate(events)
    }


PARTIAL_SUFFIX = ".partial"
CHUNK_BYTES = 256 * 1024  # ~0.6 s of ticks at 1 kHz: every finished chunk is on disk


class McapRunLog:
    """One run's MCAP log. Written to ``NAME.mcap.partial``, chunk by chunk (a chunk holds
    ~0.6 s of ticks at 1 kHz and the file is flushed after every block, so at most about a
    second is in memory), and renamed to ``NAME.mcap`` when it is finished - after a clean run
    or a fault alike. A killed run leaves the ``.partial`` file; ``hil salvage`` turns it into
    a valid, indexed MCAP holding every finished chunk."""

    def __init__(self, path: Path | str, metadata: dict[str, str], with_truth: bool) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        self._fh = open(self.partial, "wb")
        self.writer = BlockWriter(self._fh, CHUNK_BYTES)
        self.writer.start(profile="", library=f"hil {__version__}")
        self._topics: list[tuple[TopicEncoder, int]] = []
        enc = tick_encoder(with_truth)
        schema_id = self.writer.register_schema(
            enc.schema_name, "ros2msg", enc.schema_text.encode()
        )
        channel_id = self.writer.register_channel(R.TICK_TOPIC, "cdr", schema_id)
        self._topics.append((enc, channel_id))
        self._timing = timing_encoder()
        schema_id = self.writer.register_schema(
            self._timing.schema_name, "ros2msg", self._timing.schema_text.encode()
        )
        self._timing_channel = self.writer.register_channel(R.TIMING_TOPIC, "cdr", schema_id)
        self._tseq = 0
        self.origin_ns = 0
        self.writer.add_metadata("run", metadata)
        self.messages = 0
        self._seq = 0
        self._closed = False
        self.failed: str | None = None

    def set_time_origin(self, unix_s: float) -> None:
        """Log times from now on: ``unix_s`` (the wall-clock time of run time 0) + run time.
        Call before the first message (a wall-clock run's arming time)."""
        self.origin_ns = int(round(unix_s * 1e9))

    def _fail(self, exc: OSError) -> R.LogWriteError:
        """Stop writing after a failed write (the writer's state is unknown): the ``.partial``
        file keeps every chunk flushed before, for ``hil salvage``."""
        self.failed = exc.strerror or str(exc)
        self.errno = exc.errno
        try:
            self._fh.close()
        except OSError:
            pass
        err = R.LogWriteError(
            f"cannot write the log ({self.failed}); every tick before is "
            f"in {self.partial} (hil salvage {self.partial})"
        )
        err.errno = exc.errno  # type: ignore[attr-defined]
        return err

    def consume(self, block: np.ndarray) -> None:
        if self.failed:
            return
        try:
            self._consume(block)
        except OSError as exc:
            raise self._fail(exc) from None

    def consume_timing(self, block: np.ndarray) -> None:
        """The ticks' timing rows (t, lateness_us, compute_us) as ``/hil/timing`` messages."""
        if self.failed:
            return
        try:
            times = np.rint(block[:, 0] * 1e9).astype(np.int64) + self.origin_ns
            recs = self._timing.records(block, self._timing_channel, times, self._tseq)
            self.writer.add_records(self._timing_channel, recs)
            self._tseq += times.shape[0]
        except OSError as exc:
            raise self._fail(exc) from None

    def _consume(self, block: np.ndarray) -> None:
        times = np.rint(block[:, R.T] * 1e9).astype(np.int64) + self.origin_ns
        n = times.shape[0]
        for enc, channel_id in self._topics:
            self.writer.add_records(channel_id, enc.records(block, channel_id, times, self._seq))
            self.messages += n
        self._seq += n
        self._fh.flush()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        if self.failed:
            return
        try:
            self.writer.add_metadata(name, data)
        except OSError as exc:
            raise self._fail(exc) from None

    def add_events(self, events: list[dict]) -> None:
        """Run events as ``/hil/events`` messages of schema foxglove.Log (JSON), log time = the
        event's run time (+ the time origin), and as the ``events`` metadata record. Each
        event: ``t`` (s), ``level`` (debug / info / warning / error / fatal), ``message``,
        optionally ``axis``."""
        if self.failed:
            return
        import json

        try:
            schema_id = self.writer.register_schema(
                "foxglove.Log", "jsonschema", json.dumps(FOXGLOVE_LOG_SCHEMA).encode()
            )
            channel = self.writer.register_channel(R.EVENTS_TOPIC, "json", schema_id)
            for i, e in enumerate(sorted(events, key=lambda e: e["t"])):
                t_ns = max(0, int(round(float(e["t"]) * 1e9))) + self.origin_ns
                axis = e.get("axis")
                text = (f"{axis}: " if axis else "") + str(e["message"])
                msg = foxglove_log(t_ns, e.get("level", "info"), text)
                self.writer.add_message(channel, t_ns, json.dumps(msg).encode(), t_ns, i)
            self.writer.add_metadata("events", events_metadata(events))
        except OSError as exc:
            raise self._fail(exc) from None

    def close(self) -> None:
        """Finish the file and rename it; after a failed write, leave the ``.partial`` and
        raise :class:`hil.record.layout.LogWriteError` saying where the data is."""
        if self._closed:
            return
        self._closed = True
        if not self.failed:
            try:
                self.writer.finish()
                self._fh.close()
            except OSError as exc:
                raise self._fail(exc) from None
            os.replace(self.partial, self.path)
            return
        raise R.LogWriteError(
            f"the log was not finished ({self.failed}); every tick written "
            f"is in {self.partial} (hil salvage {self.partial})"
        )

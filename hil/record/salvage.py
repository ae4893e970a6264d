"""``hil salvage``: a killed run's ``NAME.mcap.partial`` into a valid, indexed MCAP.

A writer killed mid-run leaves no summary and maybe half a chunk; the official reader's
seeking path rejects such a file, but its stream reader still yields every record up to the
damage. Schemas, channels, metadata and the messages of every complete chunk are copied into
a new file by the official writer (which builds the index and summary); a ``salvage``
metadata record says where they came from and how many messages survived.
"""

from __future__ import annotations

import struct
from pathlib import Path

from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from hil.record.mcap_write import PARTIAL_SUFFIX
from hil.record.mcap_read import MCAP_MAGIC
from hil.record.layout import TICK_TOPIC
from hil.errors import ConfigError


def default_output(partial: Path) -> Path:
    name = partial.name
    if name.endswith(PARTIAL_SUFFIX):
        out = partial.with_name(name[: -len(PARTIAL_SUFFIX)])
        if not out.exists():
            return out
        return out.with_suffix(".salvaged.mcap")
    return partial.with_suffix(".salvaged.mcap")


def salvage(partial: Path | str, out: Path | str | None = None) -> dict:
    """Copy what is readable; returns {"output", "complete", "messages" (every topic), "ticks"
    (of ``/hil/tick``), "last_t_s" (the last tick's run time), "stopped_by"}. A log that is
    complete already (read to its footer) is not copied: ``output`` None, ``complete`` True."""
    src = Path(partial)
    dst = Path(out) if out else default_output(src)
    try:
        with open(src, "rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise ConfigError(src, [f"cannot read ({exc.strerror or exc})"]) from None
    if head != MCAP_MAGIC:
        raise ConfigError(
            src, ["not an MCAP file (no MCAP magic at its start): nothing to salvage"]
        )
    if dst.resolve() == src.resolve():
        raise ConfigError(dst, ["--out is the file being salvaged (allowed: another file)"])
    tmp = dst.with_name(dst.name + ".tmp")
    with open(src, "rb") as fh, open(tmp, "wb") as oh:
        writer = Writer(oh, compression=CompressionType.ZSTD)
        writer.start(profile="", library="hil salvage")
        copy = _Copy(writer)
        try:
            for record in StreamReader(fh, validate_crcs=True).records:
                copy.add(record)
        except Exception as exc:  # noqa: BLE001 - the damage ends the readable part
            copy.stopped = f"{type(exc).__name__}: {exc}"[:200]
        n, ticks, last_t, stopped, complete = (
            copy.n,
            copy.ticks,
            copy.last_t,
            copy.stopped,
            copy.complete,
        )
        writer.add_metadata(
            "salvage", {"source": str(src), "messages": str(n), "stopped_by": stopped}
        )
        writer.finish()
    if complete and stopped == "end of file":
        tmp.unlink()  # nothing was lost: no copy
        return {
            "output": None,
            "complete": True,
            "messages": n,
            "ticks": ticks,
            "last_t_s": last_t,
            "stopped_by": "nothing: the log is complete",
        }
    if n == 0:
        tmp.unlink()
        raise ConfigError(
            src, [f"no complete chunk of messages ({stopped}): nothing to salvage; no file written"]
        )
    tmp.replace(dst)
    return {
        "output": str(dst),
        "complete": False,
        "messages": n,
        "ticks": ticks,
        "last_t_s": last_t,
        "stopped_by": stopped,
    }


class _Copy:
    """Copies each readable record into ``writer``: schemas and channels renumbered, messages
    counted (the ticks and the last tick's run time too), metadata; a footer means complete."""

    def __init__(self, writer: Writer) -> None:
        self.writer = writer
        self.schemas: dict[int, int] = {}
        self.channels: dict[int, int] = {}
        self.n, self.ticks = 0, 0
        self.last_t: float | None = None
        self.tick_channel: int | None = None
        self.stopped, self.complete = "end of file", False

    def add(self, record) -> None:
        w = self.writer
        if isinstance(record, Schema):
            self.schemas[record.id] = w.register_schema(record.name, record.encoding, record.data)
        elif isinstance(record, Channel):
            if record.topic == TICK_TOPIC:
                self.tick_channel = record.id
            self.channels[record.id] = w.register_channel(
                record.topic,
                record.message_encoding,
                self.schemas.get(record.schema_id, 0),
                record.metadata,
            )
        elif isinstance(record, Message) and record.channel_id in self.channels:
            w.add_message(
                self.channels[record.channel_id],
                record.log_time,
                record.data,
                record.publish_time,
                record.sequence,
            )
            self.n += 1
            if record.channel_id == self.tick_channel:
                self.ticks += 1
                self.last_t = struct.unpack_from("<d", record.data, 4)[0]  # t, after CDR
        elif isinstance(record, Metadata):
            w.add_metadata(record.name, dict(record.metadata))
        elif isinstance(record, Footer):
            self.complete = True  # a closed log: its footer (and the magic after it) read

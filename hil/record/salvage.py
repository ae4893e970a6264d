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
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    n, ticks, last_t, stopped, tick_channel = 0, 0, None, "end of file", None
    complete = False
    tmp = dst.with_name(dst.name + ".tmp")
    with open(src, "rb") as fh, open(tmp, "wb") as oh:
        writer = Writer(oh, compression=CompressionType.ZSTD)
        writer.start(profile="", library="hil salvage")
        try:
            for record in StreamReader(fh, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = writer.register_schema(
                        record.name, record.encoding, record.data
                    )
                elif isinstance(record, Channel):
                    if record.topic == TICK_TOPIC:
                        tick_channel = record.id
                    channels[record.id] = writer.register_channel(
                        record.topic,
                        record.message_encoding,
                        schemas.get(record.schema_id, 0),
                        record.metadata,
                    )
                elif isinstance(record, Message) and record.channel_id in channels:
                    writer.add_message(
                        channels[record.channel_id],
                        record.log_time,
                        record.data,
                        record.publish_time,
                        record.sequence,
                    )
                    n += 1
                    if record.channel_id == tick_channel:
                        ticks += 1
                        last_t = struct.unpack_from("<d", record.data, 4)[0]  # t, after CDR
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
                elif isinstance(record, Footer):
                    complete = True  # a closed log: its footer (and the magic after it) read
        except Exception as exc:  # noqa: BLE001 - the damage ends the readable part
            stopped = f"{type(exc).__name__}: {exc}"[:200]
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

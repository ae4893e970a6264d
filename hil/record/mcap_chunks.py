"""An MCAP writer for blocks of fixed-size messages: a block of ticks becomes its chunk's
Message records in one numpy copy, instead of one ``add_message`` call a message.

The official writer (``mcap.writer.Writer``) costs ~7 us a message in Python; a run writes two
a tick (``/hil/tick``, ``/hil/timing``). :class:`BlockWriter` writes the same file structure
(docs/files-and-formats.md): the header, schemas and channels, the metadata, zstd chunks of
~256 KB of records each followed by their message indexes, the data end, and a summary of
schemas, channels, statistics, chunk and metadata indexes and summary offsets, then the footer.
Every record but the Message records and message indexes of a block is written with the
official record classes (``mcap.records``); those two are built from numpy arrays in the
layout the MCAP specification gives them (opcode, length, fields little-endian). The files
are read by the official readers, Python and TypeScript (tests/test_mcap_blocks.py).
"""

from __future__ import annotations

import struct
import zlib
from collections import OrderedDict

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MCAP_MAGIC = b"\x89MCAP0\r\n"
_MESSAGE_HEAD = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, log and publish time
ZSTD_LEVEL = -1
"""zstd level of the chunks (a fast level; any zstd decoder reads it): ~1.2 ms a 1000-tick block
here against 2.5 ms at the official writer's default (3), for ~5 % more bytes
(tools/bench_mcap_log.py; docs/speed.md)."""


MESSAGE_HEADER = [
    ("op", "u1"),
    ("length", "<u8"),
    ("channel", "<u2"),
    ("sequence", "<u4"),
    ("log_time", "<u8"),
    ("publish_time", "<u8"),
]
"""The fields of an MCAP Message record before its data (packed, little-endian)."""


def _message_dtype(size: int) -> np.dtype:
    return np.dtype(MESSAGE_HEADER + [("data", f"V{size}")])


def message_header(rec: np.ndarray, channel: int, times: np.ndarray, seq0: int, size: int) -> None:
    """Fill the Message record header fields of ``rec`` (messages of ``size`` bytes)."""
    rec["op"] = int(Opcode.MESSAGE)
    rec["length"] = _MESSAGE_HEAD - 9 + size
    rec["channel"] = channel
    rec["sequence"] = (seq0 + np.arange(rec.shape[0])) & 0xFFFFFFFF
    rec["log_time"] = times
    rec["publish_time"] = times


class BlockWriter:
    """MCAP to a binary stream, with :meth:`add_block` for many fixed-size messages at once.

    ``chunk_size``: a chunk is finished after the message that takes its records past it (the
    official writer's rule). Nothing is written between chunks but metadata, so a killed writer
    leaves every finished chunk readable (``hil salvage``)."""

    def __init__(self, stream, chunk_size: int) -> None:
        self._out = stream
        self._chunk_size = chunk_size
        self._zstd = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
        self._schemas: OrderedDict[int, Schema] = OrderedDict()
        self._channels: OrderedDict[int, Channel] = OrderedDict()
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._stats = Statistics(
            attachment_count=0,
            channel_count=0,
            channel_message_counts={},
            chunk_count=0,
            message_count=0,
            message_end_time=0,
            message_start_time=0,
            metadata_count=0,
            schema_count=0,
        )
        self._pos = 0
        self._dtypes: dict[int, np.dtype] = {}
        self._reset_chunk()

    # records outside chunks -------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._out.write(data)
        self._pos += len(data)

    def _record(self, record) -> int:
        """Write one official record; its offset in the file."""
        b = RecordBuilder()
        record.write(b)
        at = self._pos
        self._write(b.end())
        return at

    def start(self, profile: str = "", library: str = "") -> None:
        self._write(MCAP_MAGIC)
        self._record(Header(profile=profile, library=library))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        schema = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._schemas[sid] = schema
        self._stats.schema_count += 1
        self._record(schema)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        cid = len(self._channels) + 1
        channel = Channel(
            id=cid,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata={},
        )
        self._channels[cid] = channel
        self._stats.channel_count += 1
        self._stats.channel_message_counts[cid] = 0
        self._record(channel)
        return cid

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        b = RecordBuilder()
        Metadata(name=name, metadata=data).write(b)
        at = self._pos
        self._write(b.end())
        self._metadata_indexes.append(MetadataIndex(offset=at, length=self._pos - at, name=name))
        self._stats.metadata_count += 1

    # messages ---------------------------------------------------------------------------------
    def _reset_chunk(self) -> None:
        self._pieces: list[bytes] = []
        self._size = 0
        self._index: dict[int, list[np.ndarray]] = {}
        self._t0 = self._t1 = -1

    def _times(self, channel: int, times: np.ndarray, offsets: np.ndarray) -> None:
        self._index.setdefault(channel, []).append(np.column_stack((times, offsets)))
        lo, hi = int(times.min()), int(times.max())
        self._t0 = lo if self._t0 < 0 else min(self._t0, lo)
        self._t1 = max(self._t1, hi)
        s = self._stats
        s.message_start_time = lo if s.message_count == 0 else min(s.message_start_time, lo)
        s.message_end_time = max(s.message_end_time, hi)
        s.message_count += times.shape[0]
        s.channel_message_counts[channel] += times.shape[0]

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        """One message of any size (the run's events)."""
        b = RecordBuilder()
        Message(
            channel_id=channel_id,
            log_time=log_time,
            data=data,
            publish_time=publish_time,
            sequence=sequence,
        ).write(b)
        record = b.end()
        self._times(
            channel_id, np.array([log_time], dtype=np.uint64), np.array([self._size], np.uint64)
        )
        self._pieces.append(record)
        self._size += len(record)
        if self._size > self._chunk_size:
            self._finish_chunk()

    def add_block(
        self, channel_id: int, log_times: np.ndarray, payload: bytes, size: int, sequence0: int
    ) -> None:
        """``len(log_times)`` messages of ``size`` bytes each, back to back in ``payload``,
        with log time = publish time and sequences from ``sequence0``."""
        n = log_times.shape[0]
        if n == 0:
            return
        dtype = self._dtypes.get(size) or self._dtypes.setdefault(size, _message_dtype(size))
        rec = np.empty(n, dtype=dtype)
        message_header(rec, channel_id, log_times, sequence0, size)
        rec["data"] = np.frombuffer(payload, dtype=f"V{size}")
        self.add_records(channel_id, rec)

    def add_records(self, channel_id: int, rec: np.ndarray) -> None:
        """Message records built already (a packed structured array whose fields start with
        :data:`MESSAGE_HEADER`), on ``channel_id``."""
        n = rec.shape[0]
        step = rec.dtype.itemsize
        k = 0
        while k < n:
            # the official writer's rule: the chunk ends after the message that passes its size
            take = min(n - k, max(0, (self._chunk_size - self._size) // step) + 1)
            part = rec[k : k + take]
            offsets = self._size + step * np.arange(take, dtype=np.uint64)
            self._times(channel_id, part["log_time"], offsets)
            self._pieces.append(part.tobytes())
            self._size += step * take
            k += take
            if self._size > self._chunk_size:
                self._finish_chunk()

    def _finish_chunk(self) -> None:
        if not self._pieces:
            return
        data = b"".join(self._pieces)
        compressed = self._zstd.compress(data)
        chunk = Chunk(
            compression="zstd",
            data=compressed,
            message_start_time=self._t0,
            message_end_time=self._t1,
            uncompressed_crc=zlib.crc32(data),
            uncompressed_size=len(data),
        )
        start = self._record(chunk)
        length = self._pos - start
        offsets: dict[int, int] = {}
        index_start = self._pos
        for channel, parts in self._index.items():
            entries = np.concatenate(parts).astype("<u8")
            body = entries.tobytes()
            offsets[channel] = self._pos
            head = struct.pack(
                "<BQHI", int(Opcode.MESSAGE_INDEX), 2 + 4 + len(body), channel, len(body)
            )
            self._write(head + body)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=self._t0,
                message_end_time=self._t1,
                chunk_start_offset=start,
                chunk_length=length,
                message_index_offsets=offsets,
                message_index_length=self._pos - index_start,
                compression="zstd",
                compressed_size=len(compressed),
                uncompressed_size=len(data),
            )
        )
        self._stats.chunk_count += 1
        self._reset_chunk()

    def flush(self) -> None:
        """Finish the chunk in progress and flush the stream."""
        self._finish_chunk()
        self._out.flush()

    # the end ----------------------------------------------------------------------------------
    def finish(self) -> None:
        """The last chunk, the data end, the summary and the footer (the stream stays open)."""
        self._finish_chunk()
        self._record(DataEnd(data_section_crc=0))
        summary_start = self._pos
        b = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode, records) -> None:
            first = b.count
            for r in records:
                r.write(b)
            if b.count > first:
                groups.append(
                    SummaryOffset(
                        group_opcode=opcode,
                        group_start=summary_start + first,
                        group_length=b.count - first,
                    )
                )

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [self._stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offsets_start = summary_start + b.count
        for g in groups:
            g.write(b)
        summary = b.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
            struct.pack("<BQQQ", int(Opcode.FOOTER), 8 + 8 + 4, summary_start, offsets_start),
            crc,
        )
        self._write(summary)
        self._record(
            Footer(summary_start=summary_start, summary_offset_start=offsets_start, summary_crc=crc)
        )
        self._write(MCAP_MAGIC)

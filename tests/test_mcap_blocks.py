"""The block MCAP writer (hil.record.mcap_chunks.BlockWriter) against the official one: the
same messages, chunk boundaries and summary, read back by the official Python readers (the
indexed one and the stream reader with CRC checks); the TypeScript reader reads run logs in
tests/test_mcap_typescript.py."""

from __future__ import annotations

import io

import numpy as np
import pytest
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from hil.record.mcap_chunks import BlockWriter

CHUNK = 4096


def _blocks(rng, n_blocks: int):
    """Blocks of fixed-size messages on two channels, as a run writes them."""
    t = 0
    for _ in range(n_blocks):
        n = int(rng.integers(1, 120))
        times = (t + 1_000_000 * np.arange(n)).astype(np.int64)
        t = int(times[-1]) + 1_000_000
        yield times, rng.bytes(n * 40), rng.bytes(n * 12)


def _write_both(n_blocks: int, seed: int):
    ours, theirs = io.BytesIO(), io.BytesIO()
    a = BlockWriter(ours, CHUNK)
    b = Writer(theirs, chunk_size=CHUNK, compression=CompressionType.ZSTD)
    ids = []
    for w in (a, b):
        w.start(profile="", library="test")
        s1 = w.register_schema("Tick", "ros2msg", b"float64 t\n")
        s2 = w.register_schema("Timing", "ros2msg", b"float64 t\n")
        ids.append(
            (w.register_channel("/tick", "cdr", s1), w.register_channel("/timing", "cdr", s2))
        )
        w.add_metadata("run", {"seed": str(seed)})
    seq = [0, 0]
    for times, big, small in _blocks(np.random.default_rng(seed), n_blocks):
        n = times.size
        a.add_block(ids[0][0], times, big, 40, seq[0])
        a.add_block(ids[0][1], times, small, 12, seq[1])
        for i, tt in enumerate(times.tolist()):
            b.add_message(ids[1][0], tt, big[40 * i : 40 * (i + 1)], tt, seq[0] + i)
        for i, tt in enumerate(times.tolist()):
            b.add_message(ids[1][1], tt, small[12 * i : 12 * (i + 1)], tt, seq[1] + i)
        seq[0] += n
        seq[1] += n
    a.add_message(ids[0][0], 5, b"event", 5, 0)
    b.add_message(ids[1][0], 5, b"event", 5, 0)
    for w in (a, b):
        w.add_metadata("result", {"ok": "1"})
        w.finish()
    return ours.getvalue(), theirs.getvalue()


def _messages(data: bytes):
    reader = make_reader(io.BytesIO(data))
    return [
        (c.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data))
        for _s, c, m in reader.iter_messages(log_time_order=True)
    ]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_official_readers_read_the_same_messages_and_summary(seed):
    ours, theirs = _write_both(60, seed)
    assert _messages(ours) == _messages(theirs)
    sa = make_reader(io.BytesIO(ours)).get_summary()
    sb = make_reader(io.BytesIO(theirs)).get_summary()
    assert sa.statistics == sb.statistics
    assert [(c.topic, c.message_encoding) for c in sa.channels.values()] == [
        (c.topic, c.message_encoding) for c in sb.channels.values()
    ]
    assert [s.data for s in sa.schemas.values()] == [s.data for s in sb.schemas.values()]
    # the official writer's chunk rule: a chunk ends with the record that takes it past the
    # chunk size (the official one also puts the schemas and channels in its first chunk)
    sizes = [i.uncompressed_size for i in sa.chunk_indexes]
    assert all(CHUNK < s <= CHUNK + 31 + 40 for s in sizes[:-1]) and sizes[-1] > 0
    assert abs(len(sa.chunk_indexes) - len(sb.chunk_indexes)) <= 1
    meta = [(m.name, m.metadata) for m in make_reader(io.BytesIO(ours)).iter_metadata()]
    assert meta == [("run", {"seed": str(seed)}), ("result", {"ok": "1"})]


def test_the_stream_reader_checks_every_crc_and_the_message_indexes_point_at_messages():
    ours, _ = _write_both(40, 7)
    records = list(StreamReader(io.BytesIO(ours), validate_crcs=True, emit_chunks=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    indexes = [r for r in records if isinstance(r, MessageIndex)]
    assert len(chunks) > 3 and len(indexes) >= len(chunks)
    summary = make_reader(io.BytesIO(ours)).get_summary()
    for ci in summary.chunk_indexes:  # each chunk's index offsets land on its MessageIndex records
        for channel, offset in ci.message_index_offsets.items():
            rec = next(StreamReader(io.BytesIO(ours[offset:]), skip_magic=True).records)
            assert isinstance(rec, MessageIndex) and rec.channel_id == channel
            assert [t for t, _ in rec.records] == sorted(t for t, _ in rec.records)


def test_a_killed_writer_leaves_every_finished_chunk_readable():
    buf = io.BytesIO()
    w = BlockWriter(buf, CHUNK)
    w.start()
    ch = w.register_channel("/tick", "cdr", w.register_schema("Tick", "ros2msg", b"x"))
    times = np.arange(500, dtype=np.int64)
    w.add_block(ch, times, bytes(500 * 40), 40, 0)  # no finish: the process was killed
    got = []
    try:
        for r in StreamReader(io.BytesIO(buf.getvalue()), emit_chunks=True).records:
            got += [r] if isinstance(r, Chunk) else []
    except EndOfFile:
        pass  # the end of what a killed writer left
    per_chunk = CHUNK // (31 + 40) + 1
    assert len(got) == 500 // per_chunk  # every chunk passed its size is on the stream

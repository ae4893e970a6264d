#!/usr/bin/env python3
"""Benchmark: the cost of the MCAP run log per tick, for the writers we could use.

The rows of a 20 s simulated run (the default rig, yaw-1hz, standard) are logged again in
blocks of 1000, as the record stream hands them to the log: ``/hil/tick`` and ``/hil/timing``,
one message each a tick. Candidates:

- ``mcap-writer``: the official ``mcap.writer.Writer``, one ``add_message`` a message (the log
  before issue 25), zstd at its default level;
- ``foxglove-sdk``: foxglove-sdk's MCAP writer (Rust), one ``Channel.log`` a message;
- ``block-writer``: :class:`hil.record.mcap_chunks.BlockWriter` (what the run log uses), a
  block's Message records built in numpy, zstd level 1.

Each file is read back by the official Python reader and its ``/hil/tick`` payloads compared
with the encoder's bytes (a writer that changed a byte is no candidate). Prints the median us
a tick of --repeat runs per candidate (the encoding of the rows included) and the file size,
beside the bare loop's us a tick (tools/bench_limit.py, this run) as a share of it.

    python tools/bench_mcap_log.py [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hil.record import layout as R  # noqa: E402
from hil.record.mcap_write import CHUNK_BYTES, tick_encoder, timing_encoder  # noqa: E402
from bench_limit import limit_in_child  # noqa: E402


def run_rows(tmp: Path) -> np.ndarray:
    """The record rows of a 20 s batched run (read back from its log)."""
    from hil.config.paths import profiles_dir
    from hil.config.rigfile import load_rig
    from hil.loop.run import RunRequest, run_test
    from hil.profiles.loader import find_profile
    from hil.record.mcap_read import read_run

    log = tmp / "source.mcap"
    req = RunRequest(
        rig=load_rig(profiles_dir() / "rigs" / "simulated.toml"),
        profile=find_profile("yaw-1hz"),
        axis="az",
        duration_s=20.0,
        log_path=log,
    )
    run_test(req)
    ticks = read_run(log)[0]["/hil/tick"]
    rows = np.zeros((ticks.shape[0], R.N_FIELDS))
    for name in ticks.dtype.names:
        sub = ticks[name]
        cols = [R.INDEX[f] for f in R.FIELDS if f == name or f.startswith(name + "[")]
        rows[:, cols] = sub.reshape(len(sub), -1)
    return rows


ENC, TENC = tick_encoder(True), timing_encoder()


def _blocks(rows: np.ndarray):
    """(tick rows, timing rows, log times in ns) of each block of 1000, as the stream hands
    them to the log."""
    trows = np.zeros((rows.shape[0], R.N_TIMING))
    trows[:, 0] = rows[:, R.T]
    trows[:, 2] = 14.0
    for k in range(0, rows.shape[0], 1000):
        block = rows[k : k + 1000]
        yield block, trows[k : k + 1000], np.rint(block[:, R.T] * 1e9).astype(np.int64)


def _channels(w) -> tuple[int, int]:
    """Start an MCAP writer (the official one's API, which ours follows) with the two topics."""
    w.start()
    return tuple(  # type: ignore[return-value]
        w.register_channel(topic, "cdr", w.register_schema(e.schema_name, "ros2msg", b"x"))
        for topic, e in ((R.TICK_TOPIC, ENC), (R.TIMING_TOPIC, TENC))
    )


def _messages(block, tblock):
    """Each topic's encoded block and its message size."""
    return ((ENC.encode(block), ENC.dtype.itemsize), (TENC.encode(tblock), TENC.dtype.itemsize))


def mcap_writer(rows: np.ndarray, path: Path) -> None:
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        channels, seq = _channels(w), 0
        for block, tblock, times_ns in _blocks(rows):
            times = times_ns.tolist()
            for c, (payload, size) in zip(channels, _messages(block, tblock)):
                for i, t in enumerate(times):
                    w.add_message(c, t, payload[i * size : (i + 1) * size], t, seq + i)
            seq += len(times)
        w.finish()


def foxglove_sdk(rows: np.ndarray, path: Path) -> None:
    import foxglove

    ctx = foxglove.Context()
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=ctx)
    channels = [
        foxglove.Channel(
            topic,
            message_encoding="cdr",
            schema=foxglove.Schema(name=e.schema_name, encoding="ros2msg", data=b"x"),
            context=ctx,
        )
        for topic, e in ((R.TICK_TOPIC, ENC), (R.TIMING_TOPIC, TENC))
    ]
    for block, tblock, times_ns in _blocks(rows):
        times = times_ns.tolist()
        for c, (payload, size) in zip(channels, _messages(block, tblock)):
            log = c.log
            for i, t in enumerate(times):
                log(payload[i * size : (i + 1) * size], log_time=t)
    writer.close()


def block_writer(rows: np.ndarray, path: Path) -> None:
    from hil.record.mcap_chunks import BlockWriter

    with open(path, "wb") as fh:
        w = BlockWriter(fh, CHUNK_BYTES)
        (ch, tch), seq = _channels(w), 0
        for block, tblock, times in _blocks(rows):
            w.add_records(ch, ENC.records(block, ch, times, seq))
            w.add_records(tch, TENC.records(tblock, tch, times, seq))
            seq += times.shape[0]
        w.finish()


CANDIDATES = {
    "mcap-writer": mcap_writer,
    "foxglove-sdk": foxglove_sdk,
    "block-writer": block_writer,
}


def same_ticks(rows: np.ndarray, path: Path) -> bool:
    from mcap.reader import make_reader

    want, size = ENC.encode(rows), ENC.dtype.itemsize
    with open(path, "rb") as fh:
        got = [
            bytes(m.data)
            for _s, _c, m in make_reader(fh).iter_messages(
                topics=[R.TICK_TOPIC], log_time_order=True
            )
        ]
    return len(got) == rows.shape[0] and b"".join(got) == want[: size * len(got)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        rows = run_rows(folder)
        for name, write in CANDIDATES.items():
            path = folder / f"{name}.mcap"
            walls = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                write(rows, path)
                walls.append(time.perf_counter() - t0)
            out[name] = {
                "us_per_tick": 1e6 * statistics.median(walls) / rows.shape[0],
                "bytes_per_tick": path.stat().st_size / rows.shape[0],
                "same_tick_bytes": same_ticks(rows, path),
            }
    limit = limit_in_child()
    out["limit_us_per_tick"] = limit
    if args.json:
        print(json.dumps(out))
        return
    print(
        f"the MCAP log, per tick ({rows.shape[0]} ticks, 2 messages a tick, median of {args.repeat}):"
    )
    for name in CANDIDATES:
        r = out[name]
        print(
            f"  {name:13s} {r['us_per_tick']:6.2f} us a tick ({r['us_per_tick'] / limit:5.1%} of the "
            f"limit's {limit:.1f} us), {r['bytes_per_tick']:.0f} B a tick, same /hil/tick bytes: "
            f"{'yes' if r['same_tick_bytes'] else 'NO'}"
        )


if __name__ == "__main__":
    main()

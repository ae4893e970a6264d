"""Reading run logs back with the official ``mcap`` reader (for tests, reports and tools)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from hil.mcap_log import tick_encoder


def read_run(path: Path | str) -> tuple[dict[str, np.ndarray], dict[str, dict[str, str]]]:
    """({topic: structured array of its messages}, {metadata name: data}) of one run log."""
    chunks: dict[str, list[bytes]] = {}
    schemas: dict[str, str] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            chunks.setdefault(channel.topic, []).append(message.data)
            schemas[channel.topic] = schema.name
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    topics = {}
    for topic, parts in chunks.items():
        enc = tick_encoder(with_truth=schemas[topic] == "hil_msgs/msg/Tick")
        topics[topic] = np.frombuffer(b"".join(parts), dtype=enc.dtype)
    return topics, metadata

"""Reading run logs back with the official ``mcap`` reader (for tests, reports and tools)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from hil import records as R
from hil.mcap_log import TopicEncoder


def read_run(path: Path | str) -> tuple[dict[str, np.ndarray], dict[str, dict[str, str]]]:
    """({topic: structured array of its messages}, {metadata name: data}) of one run log."""
    encoders = {topic: TopicEncoder(topic, fields) for topic, fields in R.TOPICS.items()}
    chunks: dict[str, list[bytes]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            chunks.setdefault(channel.topic, []).append(message.data)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    topics = {t: np.frombuffer(b"".join(parts), dtype=encoders[t].dtype)
              for t, parts in chunks.items()}
    return topics, metadata

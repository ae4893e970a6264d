"""Reading run logs back with the official ``mcap`` reader (for tests, reports and tools)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from hil.record.mcap_write import tick_encoder, timing_encoder
from hil.errors import ConfigError

LOG_SCHEMAS = (
    "hil_msgs/msg/Tick",
    "hil_msgs/msg/TickNoTruth",
    "hil_msgs/msg/Timing",
    "foxglove.Log",
)
EVENT_DTYPE = np.dtype([("t", "f8"), ("level", "i4"), ("message", "U500")])
"""The ``/hil/events`` topic as :func:`read_run` returns it (run time s, foxglove.Log level)."""


MCAP_MAGIC = b"\x89MCAP0\r\n"


def read_run(path: Path | str) -> tuple[dict[str, np.ndarray], dict[str, dict[str, str]]]:
    """({topic: structured array of its messages}, {metadata name: data}) of one run log.

    Chunk CRCs are checked; a file that is not a finished, intact run log of ours (empty,
    random, truncated, bit-flipped, another schema) is a :class:`ConfigError` naming it."""
    p = Path(path)
    chunks: dict[str, list[bytes]] = {}
    schemas: dict[str, str] = {}
    try:
        with open(p, "rb") as fh:
            if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise ConfigError(p, ["not an MCAP file (no MCAP magic at its start)"])
            fh.seek(0)
            reader = make_reader(fh, validate_crcs=True)
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if schema is None or schema.name not in LOG_SCHEMAS:
                    raise ConfigError(
                        p,
                        [
                            f"topic {channel.topic}: schema "
                            f"{schema.name if schema else None!r} is not a hil run "
                            "log's"
                        ],
                    )
                chunks.setdefault(channel.topic, []).append(message.data)
                schemas[channel.topic] = schema.name
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    except ConfigError:
        raise
    except OSError as exc:
        raise ConfigError(p, [f"cannot read ({exc.strerror or exc})"]) from None
    except Exception as exc:  # noqa: BLE001 - the mcap reader's many errors for a damaged file
        raise ConfigError(
            p,
            [
                f"not a readable MCAP log ({type(exc).__name__}: "
                f"{str(exc)[:160]}); a killed run's NAME.mcap.partial needs "
                "`hil salvage` first"
            ],
        ) from None
    topics = {}
    for topic, parts in chunks.items():
        if schemas[topic] == "foxglove.Log":
            topics[topic] = _events(p, topic, parts)
            continue
        enc = (
            timing_encoder()
            if schemas[topic] == "hil_msgs/msg/Timing"
            else tick_encoder(with_truth=schemas[topic] == "hil_msgs/msg/Tick")
        )
        if any(len(part) != enc.dtype.itemsize for part in parts):
            raise ConfigError(p, [f"topic {topic}: a message is not one {schemas[topic]}"])
        topics[topic] = np.frombuffer(b"".join(parts), dtype=enc.dtype)
    return topics, metadata


def _events(p: Path, topic: str, parts: list[bytes]) -> np.ndarray:
    import json

    out = np.zeros(len(parts), dtype=EVENT_DTYPE)
    for i, part in enumerate(parts):
        try:
            m = json.loads(part)
            ts = m["timestamp"]
            out[i] = (ts["sec"] + ts["nsec"] * 1e-9, int(m["level"]), str(m["message"])[:500])
        except (ValueError, KeyError, TypeError):
            raise ConfigError(p, [f"topic {topic}: a message is not a foxglove.Log"]) from None
    return out

"""What a run keeps instead of its MCAP log when a campaign asks for less (``log = "summary"``
or ``"none"``): the metadata records the log would hold, and for a summary the stabilization
error of the tested axis decimated to ``every_s`` (the trace a robustness report plots). Same
consumer interface as :class:`hil.record.mcap_write.McapRunLog`; nothing is written to disk.
"""

from __future__ import annotations

import numpy as np

from hil.record import layout as R
from hil.record.mcap_write import events_metadata
from hil.rig.interface import Status

SAFE_STATE = int(Status.SAFE_STATE)

TRACE_EVERY_S = 0.02
"""Decimation of a summary's error trace (50 points per second of run)."""


class RunSummaryLog:
    def __init__(self, axis: str, trace: bool, rate_hz: float, every_s: float = TRACE_EVERY_S):
        self.metadata: dict[str, dict[str, str]] = {}
        self.trace = trace
        self.every_s = every_s
        self._col = R.INDEX[f"{axis}_stabilization_error"]
        self._step = max(1, int(round(every_s * rate_hz)))
        self._seen = 0
        self._t: list[np.ndarray] = []
        self._err: list[np.ndarray] = []

    def consume(self, block: np.ndarray) -> None:
        if not self.trace or not len(block):
            return
        first = (-self._seen) % self._step  # the block's first row on the decimation grid
        rows = block[first :: self._step]
        rows = rows[(rows[:, R.STATUS].astype(np.int64) & SAFE_STATE) == 0]
        self._t.append(rows[:, R.T].copy())
        self._err.append(rows[:, self._col] * 1e6)
        self._seen += len(block)

    def consume_timing(self, block: np.ndarray) -> None:
        pass

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self.metadata[name] = dict(data)

    def add_events(self, events: list[dict]) -> None:
        self.metadata["events"] = events_metadata(events)

    def close(self) -> None:
        pass

    def error_trace(self) -> dict | None:
        """{"t_s": [...], "error_urad": [...]} (run time, stabilization error), or None."""
        if not self.trace:
            return None
        t = np.concatenate(self._t) if self._t else np.zeros(0)
        e = np.concatenate(self._err) if self._err else np.zeros(0)
        return {"t_s": [round(float(x), 6) for x in t], "error_urad": [float(x) for x in e]}


class ErrorWindow:
    """The tested axis's stabilization error over ``length_s`` from ``start_s`` after the first
    row, every ``every``-th tick: what a campaign report's trace figure draws, kept as the run
    goes so the report need not read the whole MCAP log back. A record-stream consumer."""

    def __init__(self, axis: str, start_s: float, length_s: float, every: int = 2) -> None:
        self._col = R.INDEX[f"{axis}_stabilization_error"]
        self.start_s, self.length_s, self.every = start_s, length_s, every
        self._t0: float | None = None
        self._seen = 0
        self._t: list[np.ndarray] = []
        self._err: list[np.ndarray] = []

    def consume(self, block: np.ndarray) -> None:
        if not len(block):
            return
        if self._t0 is None:
            self._t0 = float(block[0, R.T])
        first = (-self._seen) % self.every
        self._seen += len(block)
        rows = block[first :: self.every]
        rel = rows[:, R.T] - self._t0
        sel = (rel >= self.start_s - 1e-9) & (rel < self.start_s + self.length_s - 1e-9)
        if sel.any():
            self._t.append(rel[sel])
            self._err.append(rows[sel, self._col] * 1e6)

    def close(self) -> None:
        pass

    def trace(self) -> dict:
        """{"t_s": time since the first row, "error_urad": ...} (4 significant digits)."""
        t = np.concatenate(self._t) if self._t else np.zeros(0)
        e = np.concatenate(self._err) if self._err else np.zeros(0)
        return {
            "t_s": [round(float(x), 6) for x in t],
            "error_urad": [float(f"{x:.4g}") for x in e],
            "from_first_row": True,
        }

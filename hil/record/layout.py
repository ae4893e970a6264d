"""The per-tick record: one fixed layout of float64 fields, and the stream that carries it.

The loop fills one preallocated row per tick by index (constants below), the stream copies it
into a preallocated block, and full blocks go to the consumers (the MCAP log, live telemetry).
Consumers are the only ones that encode; the loop never allocates or does I/O for them.

Each row becomes one MCAP message on ``/hil/tick`` (one Foxglove schema, fields grouped by
name: raw signals, loop state, ground truth). Fields are float64 except where ``INT_FIELDS``
says int64 and ``STATUS`` (uint32, last).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np


def _names(prefix: str, n: int) -> list[str]:
    return [f"{prefix}[{i}]" for i in range(n)]


RAW_FIELDS = ["t"] + _names("accel_v", 12) + _names("gyro_dps", 3) + _names("encoder_counts", 2)
LOOP_FIELDS = [
    "alpha_array_x",
    "alpha_array_y",
    "alpha_array_z",  # rad/s^2, eqs. 2.44-2.46, before filtering
    "az_rate_measured",
    "az_accel_measured",  # rad/s, rad/s^2, rotated into the azimuth axis
    "el_rate_measured",
    "el_accel_measured",
    "az_angle_encoder",
    "el_angle_encoder",  # rad, relative (gimbal to base)
    "az_rate_fused",
    "az_accel_fused",
    "el_rate_fused",
    "el_accel_fused",  # Kalman estimates
    "az_torque",
    "el_torque",  # N m, controller output after the limit
    "az_command_v",
    "el_command_v",  # V, written to the drives
    "az_stabilization_error",
    "el_stabilization_error",  # rad, integral of the fused rate (3.5)
    "az_gyro_integral",
    "el_gyro_integral",  # rad, integral of the raw gyro rate (diagnostic)
    # 0 = own law; the standard fallback: 1 = array invalid, 2 = bearing not driven (dob-ff)
    "az_controller_mode",
    "el_controller_mode",
]
TRUTH_FIELDS = ["az_true_angle", "el_true_angle", "az_true_rate", "el_true_rate"]

# status last: the only 4-byte field of the CDR message, so every float64 stays aligned
FIELDS = tuple(RAW_FIELDS + LOOP_FIELDS + TRUTH_FIELDS + ["status"])
INDEX = {name: i for i, name in enumerate(FIELDS)}
N_FIELDS = len(FIELDS)

T = INDEX["t"]
ACCEL_V = INDEX["accel_v[0]"]
GYRO_DPS = INDEX["gyro_dps[0]"]
ENCODER = INDEX["encoder_counts[0]"]
STATUS = INDEX["status"]
LOOP0 = INDEX[LOOP_FIELDS[0]]
LOOP_END = INDEX[TRUTH_FIELDS[0]]  # one past the loop's fields
FUSED0 = INDEX["az_rate_fused"]  # the fused loop's own outputs follow in LOOP_FIELDS order
TRUTH0 = INDEX[TRUTH_FIELDS[0]]

# the machine's timing of each tick, on its own channel: the tick rows stay identical for the
# same seed, rig and version (what a clock measures is not)
TIMING_TOPIC = "/hil/timing"
EVENTS_TOPIC = "/hil/events"  # run events as foxglove.Log messages (JSON), on a viewer's timeline
TIMING_FIELDS = ("t", "lateness_us", "compute_us")  # tick time; wake after its deadline; the
N_TIMING = len(TIMING_FIELDS)  # loop thread's whole work for it, wake to after its push (us)

INT_FIELDS = frozenset(_names("encoder_counts", 2))

TICK_TOPIC = "/hil/tick"
TICK_FIELDS = FIELDS
TICK_FIELDS_NO_TRUTH = tuple(f for f in FIELDS if f not in TRUTH_FIELDS)
"""One message per tick with every field (one MCAP message costs ~4 us to write, so one per
tick rather than one per group); rigs without ground truth log the fields without the truth."""


class LogWriteError(RuntimeError):
    """A consumer could not store the rows (full disk, file size limit, a failed recorder): the
    loop stops safely; the message names the file that holds what was written before."""


class RecordConsumer(Protocol):
    def consume(self, block: np.ndarray) -> None:
        """Rows of one block (n x N_FIELDS, float64); the array is reused after the call."""
        ...

    def close(self) -> None: ...


class TimingConsumer(Protocol):
    def consume_timing(self, block: np.ndarray) -> None:
        """Timing rows (n x N_TIMING: t, lateness_us, compute_us), one per tick, in order."""
        ...

    def close(self) -> None:
        """Finish (the stream closes every consumer it has)."""
        ...


class RecordStream:
    """Fixed-size blocks of per-tick rows handed to consumers when full (and on flush).

    With a ``storage`` (the recorder's shared-memory ring, :mod:`hil.record.recorder`) each row goes
    straight into the storage (``put``: the same few operations every tick, so nothing in the
    record path runs cold once every N ticks; a full ring drops and counts the row), and the
    consumers get their blocks from it (``take``) instead of from a copy of their own. The
    storage is closed with the consumers.
    """

    def __init__(
        self,
        consumers: list[RecordConsumer],
        block_rows: int = 1000,
        storage=None,
        timing: Sequence[TimingConsumer] = (),
    ) -> None:
        """``timing``: the consumers of the timing rows (``push_timing``), e.g. the log; with a
        ``storage`` the timing rows go to it (``put_timing``)."""
        self.consumers = list(consumers)
        self.timing = list(timing)
        self.storage = storage
        self.block = np.zeros((block_rows if storage is None else 0, N_FIELDS))
        self.tblock = np.zeros((block_rows if storage is None else 0, N_TIMING))
        self.block_rows = block_rows
        self.fill = 0
        self.tfill = 0
        self.rows_total = 0
        if storage is not None:
            self.push = self._push_to_storage  # type: ignore[method-assign]
            self.push_timing = storage.put_timing  # type: ignore[method-assign]
            self._put = storage.put

    def push(self, row: np.ndarray) -> None:
        self.block[self.fill] = row
        self.fill += 1
        if self.fill == self.block_rows:
            self.flush()

    def _push_to_storage(self, row: np.ndarray) -> None:
        self._put(row)  # the consumers of a storage (the log, the metric) are on its side
        self.fill += 1
        if self.fill == self.block_rows and self.consumers:
            self.flush()

    def push_block(self, rows: np.ndarray) -> None:
        """Rows of many ticks at once (a compiled block): the consumers see the same blocks as
        one ``push`` a row would give them."""
        if self.storage is not None:
            for row in rows:
                self.push(row)
            return
        k, n = 0, rows.shape[0]
        while k < n:
            take = min(self.block_rows - self.fill, n - k)
            self.block[self.fill : self.fill + take] = rows[k : k + take]
            self.fill += take
            k += take
            if self.fill == self.block_rows:
                self.flush()

    def push_timing_block(self, trows: np.ndarray) -> None:
        """Timing rows of many ticks at once (:meth:`push_block`'s)."""
        if self.storage is not None:
            for trow in trows:
                self.push_timing(trow)
            return
        k, n = 0, trows.shape[0]
        while k < n:
            take = min(self.block_rows - self.tfill, n - k)
            self.tblock[self.tfill : self.tfill + take] = trows[k : k + take]
            self.tfill += take
            k += take
            if self.tfill == self.block_rows:
                self._flush_timing()

    def push_timing(self, trow: np.ndarray) -> None:
        self.tblock[self.tfill] = trow
        self.tfill += 1
        if self.tfill == self.block_rows:
            self._flush_timing()

    def _flush_timing(self) -> None:
        if self.tfill:
            part = self.tblock[: self.tfill]
            self.tfill = 0
            for c in self.timing:
                c.consume_timing(part)

    def flush(self) -> None:
        self._flush_timing()
        if self.fill and self.storage is not None and not self.consumers:
            self.rows_total += self.fill
            self.fill = 0
        if self.fill:
            part = self.block[: self.fill] if self.storage is None else self.storage.take()
            failed: LogWriteError | None = None
            for c in self.consumers:  # a failing log must not starve the others of the block
                try:
                    c.consume(part)
                except LogWriteError as exc:
                    failed = exc
            self.rows_total += self.fill
            self.fill = 0
            if failed is not None:
                raise failed

    def close(self) -> None:
        """Flush what is buffered, then close every consumer even if one of them fails."""
        errors: list[BaseException] = []
        try:
            self.flush()
        except BaseException as exc:  # noqa: BLE001 - the remaining consumers must still close
            errors.append(exc)
        for c in (
            self.consumers
            + [c for c in self.timing if c not in self.consumers]
            + ([self.storage] if self.storage is not None else [])
        ):
            try:
                c.close()
            except BaseException as exc:  # noqa: BLE001
                errors.append(exc)
        if errors:
            raise errors[0]

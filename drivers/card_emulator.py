"""The serial card's emulator: frames of a software plant's gyro and encoder signals on a
pseudo-terminal, so the real driver (pyserial) reads them as it would read the card.

The master side of ``os.openpty()`` is written without blocking (a frame that does not fit
is dropped and counted, as a card would overrun); the slave side's name is the port the
driver opens. Fault knobs: ``corrupt_fraction`` flips one random bit in that fraction of the
bytes sent, ``stop()`` stops sending (a dead card), ``resume()`` starts again.
"""

from __future__ import annotations

import fcntl
import os
import tty

import numpy as np

from drivers.serial_frames import FrameEncoder, FrameFormat


class CardEmulator:
    def __init__(self, fmt: FrameFormat, corrupt_fraction: float = 0.0, seed: int = 0) -> None:
        self.encoder = FrameEncoder(fmt)
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no line discipline: bytes pass unchanged
        fl = fcntl.fcntl(self.master, fcntl.F_GETFL)
        fcntl.fcntl(self.master, fcntl.F_SETFL, fl | os.O_NONBLOCK)
        self.port = os.ttyname(self._slave)
        self.corrupt_fraction = corrupt_fraction
        self._rng = np.random.default_rng(seed)
        self.seq = 0
        self.sent = 0
        self.dropped = 0
        self.corrupted_bytes = 0
        self.stopped = False

    def send(self, gyro_dps, encoder_counts, status: int = 0) -> None:
        """One frame (the next sequence number) unless stopped."""
        if self.stopped:
            return
        frame = self.encoder.encode(self.seq, gyro_dps, encoder_counts, status)
        self.seq = (self.seq + 1) & 0xFFFF
        if self.corrupt_fraction > 0:
            hits = np.flatnonzero(self._rng.random(len(frame)) < self.corrupt_fraction)
            if hits.size:
                b = bytearray(frame)
                for i in hits:
                    b[i] ^= 1 << int(self._rng.integers(8))
                frame = bytes(b)
                self.corrupted_bytes += hits.size
        try:
            os.write(self.master, frame)
            self.sent += 1
        except BlockingIOError:
            self.dropped += 1

    def stop(self) -> None:
        self.stopped = True

    def resume(self) -> None:
        self.stopped = False

    def close(self) -> None:
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

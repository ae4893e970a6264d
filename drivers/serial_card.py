"""The gyro/encoder serial card through pyserial (docs/serial-card-protocol.md).

:meth:`SerialCard.fill` is called once per tick: it reads whatever bytes are waiting without
blocking the loop (``read_timeout_s = 0``; a positive value waits that long for a frame, which
the bench-sim rig uses in virtual time), decodes them, and writes the newest frame's gyro rates
and encoder counts into the raw sample; without a fresh frame the previous values stay and the
sample is flagged ``GYRO_STALE | ENCODER_STALE``; a frame lost to a CRC error since the last
tick flags ``FRAME_ERROR``, and so does a frame repaired by single-bit correction (a repair is
a plausible guess, so it counts toward the CRC-burst limit like a loss). The counters (CRC
errors, garbage bytes, sequence gaps, stale ticks) are the decoder's and this object's, for the
run summary.
"""

from __future__ import annotations

import time

import serial

from hil.rig.interface import RawSample, Status
from drivers.serial_frames import FrameDecoder, FrameFormat

_STALE = int(Status.GYRO_STALE | Status.ENCODER_STALE)
_GYRO_BITS, _ENC_AZ, _ENC_EL = 0b111, 1 << 3, 1 << 4


class SerialCard:
    def __init__(
        self,
        port: str,
        baudrate: int,
        fmt: FrameFormat,
        read_timeout_s: float = 0.0,
        ser: serial.SerialBase | None = None,
    ) -> None:
        self.ser = ser or serial.serial_for_url(port, baudrate, timeout=0)
        self.decoder = FrameDecoder(fmt)
        self.read_timeout_s = read_timeout_s
        self.stale_ticks = 0
        self._crc_seen = 0
        self._gyro = [0.0, 0.0, 0.0]
        self._enc = [0, 0]

    def _drain(self) -> list:
        n = self.ser.in_waiting
        return self.decoder.feed(self.ser.read(n)) if n else []

    def fill(self, sample: RawSample) -> None:
        frames = self._drain()
        if not frames and self.read_timeout_s > 0:
            deadline = time.perf_counter() + self.read_timeout_s
            while not frames:
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    break
                self.ser.timeout = remaining
                first = self.ser.read(1)
                self.ser.timeout = 0
                if not first:
                    break
                frames = self.decoder.feed(first) + self._drain()
        status = 0
        if frames:
            f = frames[-1]  # the newest frame wins
            self._gyro[0], self._gyro[1], self._gyro[2] = f.gyro_dps
            self._enc[0], self._enc[1] = f.encoder_counts
            if f.status & _GYRO_BITS:
                status |= int(Status.GYRO_STALE)
            if f.status & (_ENC_AZ | _ENC_EL):
                status |= int(Status.ENCODER_STALE)
        else:
            status |= _STALE
            self.stale_ticks += 1
        g = sample.gyro_dps
        g[0], g[1], g[2] = self._gyro
        e = sample.encoder_counts
        e[0], e[1] = self._enc
        bad = self.decoder.crc_errors  # lost and corrected frames alike (a repair is a guess)
        if bad != self._crc_seen:
            self._crc_seen = bad
            status |= int(Status.FRAME_ERROR)
        sample.status |= status

    def stats(self) -> dict:
        d = self.decoder
        return {
            "frames": d.frames,
            "crc_errors": d.crc_errors,
            "corrected": d.corrected,
            "implausible": d.implausible,
            "garbage_bytes": d.garbage_bytes,
            "sequence_gaps": d.sequence_gaps,
            "repeated_frames": d.repeated_frames,
            "stale_ticks": self.stale_ticks,
        }

    def close(self) -> None:
        self.ser.close()

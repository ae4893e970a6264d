"""The serial card's frames (docs/serial-card-protocol.md): encoding and a resynchronizing
decoder. Pure: bytes in, frames out, no I/O.

The decoder never raises on any input and yields only frames whose CRC-16/CCITT checks
(``binascii.crc_hqx``, 0.3 us per frame); it counts CRC errors, garbage bytes and sequence gaps.

Single-bit correction (``correct_single_bit``, off by default): CRC-16/CCITT has a Hamming
distance of 4 at this length, so a frame with exactly one flipped bit in seq..crc is repaired
from its syndrome. But 208 of the 65,536 syndromes name a single bit, so a window with *more*
damage - or random bytes that happen to hold the sync word - is "corrected" into a wrong frame
about once in 315 (measured: 234 of 71,428 bad frames, gyro rates up to 21,416 deg/s). A
corrected frame is therefore accepted only if it is also plausible: every gyro rate within the
sensor's range, each rate and encoder count within its largest change per frame of the last
accepted frame, the status within its defined bits and the sequence number a small step ahead
(``implausible`` counts the rejected ones). ``corrected`` counts the accepted ones, and the
serial card flags them like lost frames, so they count toward the CRC-burst limit. Every
frame, corrected or not, must have its rates within range and its status within the defined
bits (CRC-16 also passes some 4-bit errors). Measured by ``tools/measure_frame_correction.py``
(64,285 damaged frames of a 1 Hz yaw per kind): 1 flipped bit, all repaired and right;
3 bits, 456 accepted of which 454 wrong (up to 21,500 deg/s) without the check; with it, see
docs/serial-card-protocol.md.
"""

from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile

FRAME_LEN = 28
_BODY = slice(2, 26)


STATUS_BITS = 0x1F  # the card's defined status bits (docs/serial-card-protocol.md)
MAX_SEQ_STEP = 16  # a corrected frame's sequence number must follow the last one this closely


@dataclass(frozen=True)
class FrameFormat:
    sync: int = 0xA55A
    byte_order: str = "little"
    gyro_lsb_dps: float = 1e-5
    crc_init: int = 0xFFFF
    correct_single_bit: bool = False
    # plausibility of a corrected frame (0 = no check of that field)
    max_gyro_dps: float = 375.0  # the gyro's range
    max_gyro_step_dps: float = 5.0  # largest rate change between two frames
    max_encoder_step_counts: tuple[int, int] = (0, 0)  # largest count change per frame (az, el)

    @classmethod
    def from_spec(
        cls, frame, gyro_range_dps: float = 375.0, counts_per_rev: tuple[int, int] | None = None
    ) -> FrameFormat:
        """From a rig file's ``serial.frame`` table, the gyros' range and the encoders'
        resolution (for the largest encoder step per frame)."""
        steps = (
            (0, 0)
            if counts_per_rev is None
            else tuple(
                max(1, int(math.ceil(frame.max_encoder_step_deg / 360.0 * c)))
                for c in counts_per_rev
            )
        )
        return cls(
            frame.sync,
            frame.byte_order,
            frame.gyro_lsb_dps,
            frame.crc_init,
            frame.correct_single_bit,
            gyro_range_dps,
            frame.max_gyro_step_dps,
            steps,
        )

    @classmethod
    def from_rig(cls, spec: RigFile) -> FrameFormat:
        ax = spec.axes
        return cls.from_spec(
            spec.serial.frame,
            spec.gyros.range_dps,
            (ax.az.encoder_counts_per_rev, ax.el.encoder_counts_per_rev),
        )

    @property
    def prefix(self) -> str:
        return "<" if self.byte_order == "little" else ">"

    @property
    def sync_bytes(self) -> bytes:
        return self.sync.to_bytes(2, self.byte_order)


class Frame:
    """One decoded frame: seq, gyro rates in deg/s, encoder counts, status bits."""

    __slots__ = ("seq", "gyro_dps", "encoder_counts", "status")

    def __init__(
        self,
        seq: int,
        gyro_dps: tuple[float, float, float],
        encoder_counts: tuple[int, int],
        status: int,
    ) -> None:
        self.seq = seq
        self.gyro_dps = gyro_dps
        self.encoder_counts = encoder_counts
        self.status = status


class FrameEncoder:
    def __init__(self, fmt: FrameFormat) -> None:
        self.fmt = fmt
        self._body = struct.Struct(fmt.prefix + "H3i2iH")
        self._crc = struct.Struct(fmt.prefix + "H")

    def encode(self, seq: int, gyro_dps, encoder_counts, status: int = 0) -> bytes:
        lsb = self.fmt.gyro_lsb_dps
        body = self._body.pack(
            seq & 0xFFFF,
            *(int(round(g / lsb)) for g in gyro_dps),
            int(encoder_counts[0]),
            int(encoder_counts[1]),
            status & 0xFFFF,
        )
        return (
            self.fmt.sync_bytes + body + self._crc.pack(binascii.crc_hqx(body, self.fmt.crc_init))
        )


class FrameDecoder:
    """Feed bytes, get the valid frames they complete (``feed`` returns a list, maybe empty)."""

    def __init__(self, fmt: FrameFormat, max_buffer: int = 4096) -> None:
        self.fmt = fmt
        self._sync = fmt.sync_bytes
        self._body = struct.Struct(fmt.prefix + "H3i2iH")
        self._crc = struct.Struct(fmt.prefix + "H")
        self._buf = bytearray()
        self._max = max_buffer
        self.crc_errors = 0
        self.garbage_bytes = 0
        self.sequence_gaps = 0
        self.repeated_frames = 0
        self.frames = 0
        self._last_seq: int | None = None
        self.corrected = 0
        self.implausible = 0
        self._syndromes = _single_bit_syndromes(fmt) if fmt.correct_single_bit else {}
        self._last: tuple[int, int, int, int, int] | None = None  # gx, gy, gz, ea, ee (raw)
        lsb = fmt.gyro_lsb_dps
        self._max_g = fmt.max_gyro_dps / lsb if fmt.max_gyro_dps > 0 else math.inf
        self._max_dg = fmt.max_gyro_step_dps / lsb if fmt.max_gyro_step_dps > 0 else math.inf
        self._max_de = tuple(c if c > 0 else math.inf for c in fmt.max_encoder_step_counts)

    def _in_range(self, g: tuple[int, int, int], status: int) -> bool:
        """Every frame: the gyro rates within the sensor's range, the status its defined bits
        (a CRC-16 also passes some 4-bit errors: measured 2 in 64,285 such frames)."""
        return not status & ~STATUS_BITS and all(abs(x) <= self._max_g for x in g)

    def _plausible(self, seq: int, g: tuple[int, int, int], ea: int, ee: int, status: int) -> bool:
        """Whether a corrected frame's fields could have come from the card (module doc)."""
        if not self._in_range(g, status):
            return False
        if self._last is None or self._last_seq is None:
            return True
        step = (seq - self._last_seq) & 0xFFFF
        if not 1 <= step <= MAX_SEQ_STEP:
            return False
        last = self._last
        if any(abs(x - y) > self._max_dg * step for x, y in zip(g, last[:3])):
            return False
        return (
            abs(ea - last[3]) <= self._max_de[0] * step
            and abs(ee - last[4]) <= self._max_de[1] * step
        )

    def _correct(self, body: bytes, crc: int) -> bytes | None:
        """The body with its one flipped bit undone, or None (not a single-bit error)."""
        where = self._syndromes.get(binascii.crc_hqx(body, self.fmt.crc_init) ^ crc)
        if where is None:
            return None
        if where < 0:  # the bit was in the CRC field: the body is right
            return body
        b = bytearray(body)
        b[where >> 3] ^= 1 << (where & 7)
        return bytes(b)

    def feed(self, data: bytes) -> list[Frame]:
        buf = self._buf
        buf += data
        out: list[Frame] = []
        lsb = self.fmt.gyro_lsb_dps
        i = 0
        n = len(buf)
        while True:
            j = buf.find(self._sync, i)
            if j < 0:
                # a sync may start at the end (a byte not yet counted: i < n)
                keep = 1 if n > i and buf[-1] == self._sync[0] else 0
                self.garbage_bytes += n - i - keep
                i = n - keep
                break
            self.garbage_bytes += j - i
            if n - j < FRAME_LEN:
                i = j
                break
            body = bytes(buf[j + 2 : j + 26])
            (crc,) = self._crc.unpack_from(buf, j + 26)
            if binascii.crc_hqx(body, self.fmt.crc_init) != crc:
                self.crc_errors += 1
                fixed = self._correct(body, crc) if self._syndromes else None
                if fixed is None:
                    i = j + 1
                    continue
                seq, gx, gy, gz, ea, ee, status = self._body.unpack(fixed)
                if not self._plausible(seq, (gx, gy, gz), ea, ee, status):
                    self.implausible += 1
                    i = j + 1
                    continue
                self.corrected += 1
            else:
                seq, gx, gy, gz, ea, ee, status = self._body.unpack(body)
                if not self._in_range((gx, gy, gz), status):
                    self.implausible += 1
                    i = j + 1
                    continue
            self._last = (gx, gy, gz, ea, ee)
            if self._last_seq is not None:
                step = (seq - self._last_seq) & 0xFFFF
                if step == 0:  # the same number again: a repeated frame, not 65535 lost ones
                    self.repeated_frames += 1
                else:
                    self.sequence_gaps += step - 1
            self._last_seq = seq
            self.frames += 1
            out.append(Frame(seq, (gx * lsb, gy * lsb, gz * lsb), (ea, ee), status))
            i = j + FRAME_LEN
        del buf[:i]
        if len(buf) > self._max:  # never grows without bound on a stream of garbage
            self.garbage_bytes += len(buf) - FRAME_LEN
            del buf[: len(buf) - FRAME_LEN]
        return out


def _single_bit_syndromes(fmt: FrameFormat) -> dict[int, int]:
    """{syndrome: bit index in the body (byte * 8 + bit), or -1 for a bit of the CRC field}.

    CRC is linear: crc(body ^ e, init) ^ crc(body, init) = crc(e, 0), so each single-bit error
    pattern of the 24-byte body has a fixed syndrome; an error in the received CRC's own bits
    shows as that bit. All 208 syndromes are distinct (checked here)."""
    table: dict[int, int] = {}
    zero = bytes(24)
    for byte in range(24):
        for bit in range(8):
            e = bytearray(zero)
            e[byte] ^= 1 << bit
            table[binascii.crc_hqx(bytes(e), 0)] = byte * 8 + bit
    for k in range(16):
        table[1 << k] = -1
    if len(table) != 24 * 8 + 16:
        raise AssertionError("CRC syndromes of single-bit errors are not distinct")
    return table

"""The ``bench-sim`` rig: the software plant for the NI part (accelerometers, torque outputs),
the serial path real - the card emulator writes the plant's gyro and encoder signals as frames
on a pseudo-terminal and :class:`~drivers.serial_card.SerialCard` reads them through pyserial,
decoding, resynchronizing and flagging stale data exactly as on the bench.

Fault plans add ``card_stopped`` (the emulator stops sending) and ``card_corruption`` (a bit
flipped in ``fraction`` of the bytes) to the software plant's faults.
"""

from __future__ import annotations

from typing import Any

from hil.rig.interface import RawSample, Status
from hil.config.rigfile import RigFile
from drivers.serial_frames import FrameFormat

from drivers.card_emulator import CardEmulator
from drivers.serial_card import SerialCard
from drivers.simulated import SimulatedRig

_SIM_STALE = int(Status.GYRO_STALE | Status.ENCODER_STALE)


class BenchSimRig(SimulatedRig):
    """The software plant behind a real serial path: its gyro and encoder frames go through
    the card emulator on a pseudo-terminal and the pyserial driver (arguments as for
    :class:`SimulatedRig`)."""

    def __init__(self, spec: RigFile, *args: Any, **kwargs: Any) -> None:
        super().__init__(spec, *args, **kwargs)
        ser = spec.serial
        fmt = FrameFormat.from_rig(spec)
        self.emulator = CardEmulator(fmt, seed=self.seed)
        self.card = SerialCard(self.emulator.port, ser.baudrate, fmt, ser.read_timeout_s)
        self._card_faults = [
            f for f in self.faults if f.kind in ("card_stopped", "card_corruption")
        ]

    def _send_frame(self) -> None:
        if self._card_faults:
            t = self._tick * self.period - self._loop_start_s
            stopped, fraction = False, 0.0
            for f in self._card_faults:
                if f.active(t):
                    if f.kind == "card_stopped":
                        stopped = True
                    else:
                        fraction = max(fraction, f.fraction)
            self.emulator.stopped = stopped
            self.emulator.corrupt_fraction = fraction
        self.emulator.send(self._gyro_buf, self._encoder_counts())

    def _sample_now(self) -> None:
        super()._sample_now()
        self._send_frame()

    def _advance(self) -> None:
        super()._advance()
        self._send_frame()

    def read(self, sample: RawSample) -> None:
        super().read(sample)  # the NI part (and the plant's own gyro values, replaced below)
        sample.status &= ~_SIM_STALE
        self.card.fill(sample)

    def diagnostics(self) -> dict:
        """The serial path's counters for the run summary and the log."""
        e = self.emulator
        return {
            "serial": self.card.stats(),
            "emulator": {
                "sent": e.sent,
                "dropped": e.dropped,
                "corrupted_bytes": e.corrupted_bytes,
            },
        }

    def close(self) -> None:
        try:
            super().close()
        finally:
            self.card.close()
            self.emulator.close()

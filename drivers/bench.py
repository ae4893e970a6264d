"""The bench rig: NI-DAQmx for the accelerometers and torque outputs (:mod:`drivers.nidaq`),
the serial card for gyros and encoders (:mod:`drivers.serial_card`), paced by the NI input's
sample clock. Satisfies :class:`hil.rig.interface.Rig`; nothing above it knows it is hardware.
"""

from __future__ import annotations

from hil.rig.interface import RawSample, RigLifecycle, RigState, Status
from hil.config.rigfile import RigFile
from drivers.serial_frames import FrameFormat

from drivers.nidaq import DaqSampleClock, NiDaqIO
from drivers.serial_card import SerialCard

_LATE = int(Status.ACQUISITION_LATE)
_CLIPPED = int(Status.OUTPUT_CLIPPED)


class BenchRig(RigLifecycle):
    ground_truth = None  # hardware: the true inertial state is not measurable

    def __init__(self, spec: RigFile, serial_port=None) -> None:
        super().__init__()
        self.spec = spec
        self.io = NiDaqIO(spec)
        self.tick_source = DaqSampleClock(self.io)
        ser = spec.serial
        self._serial_args = (
            ser.port,
            ser.baudrate,
            FrameFormat.from_rig(spec),
            ser.read_timeout_s,
            serial_port,
        )
        self.card: SerialCard | None = None
        lim = (spec.axes.az.output_limit_v, spec.axes.el.output_limit_v)
        self._limit = lim
        self.last_volts = (0.0, 0.0)
        self._late_seen = 0
        self._clip_status = 0

    def arm(self) -> None:
        self._enter_armed()
        port, baud, fmt, timeout, ser = self._serial_args
        self.card = SerialCard(port, baud, fmt, timeout, ser)
        self.io.open()  # writes 0 V before the input clock starts
        self.last_volts = (0.0, 0.0)
        self.tick_source.start()

    def activate(self) -> None:
        self._enter_active()

    def read(self, sample: RawSample) -> None:
        sample.accel_v[:] = self.io.accel_v  # read by the tick source at the sample clock
        sample.status = (_LATE if self.io.late_reads != self._late_seen else 0) | self._clip_status
        self._clip_status = 0
        self._late_seen = self.io.late_reads
        self.card.fill(sample)
        clock = self.tick_source
        sample.tick = clock.tick
        sample.t = clock.tick * clock.period

    def write(self, az_volts: float, el_volts: float) -> None:
        if self.state is not RigState.ACTIVE:
            az_volts = el_volts = 0.0
        la, le = self._limit
        if az_volts > la or az_volts < -la or el_volts > le or el_volts < -le:
            self._clip_status = _CLIPPED  # reported with the next sample
            az_volts = max(-la, min(la, az_volts))
            el_volts = max(-le, min(le, el_volts))
        self.io.write(az_volts, el_volts)
        self.last_volts = (az_volts, el_volts)

    def safe(self) -> None:
        if self.io.writer is not None:
            self.io.write(0.0, 0.0)
        self.last_volts = (0.0, 0.0)
        self._enter_safe()

    def close(self) -> None:
        try:
            self.io.close()  # 0 V first
            self.last_volts = (0.0, 0.0)
        finally:
            if self.card is not None:
                self.card.close()
            self._enter_closed()

    def diagnostics(self) -> dict:
        d = {
            "late_reads": self.io.late_reads,
            "skipped_ticks": self.tick_source.skipped,
            "warnings": list(self.io.warnings),
        }
        if self.card is not None:
            d["serial"] = self.card.stats()
        return d

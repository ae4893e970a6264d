"""``bench-sim``: the software plant for the NI-DAQmx part, the serial path real (pyserial and
the card emulator on a pseudo-terminal); every injectable fault, the card's too."""

from __future__ import annotations

from drivers.kinds.serial_rules import one_frame_per_tick
from hil.config.faults import FAULT_KINDS
from hil.rig.kind import RigKindBase


class BenchSimKind(RigKindBase):
    name = "bench-sim"
    summary = "the software plant with the serial card emulated on a pseudo-terminal"
    requires = ("plant", "serial")
    refuses = ("daq",)
    faults = FAULT_KINDS
    templates = ("bench-sim",)

    def check(self, spec) -> str | None:
        if spec.serial.port != "pty":
            return (
                f"serial.port = {spec.serial.port!r}: a bench-sim rig creates its "
                "card emulator's pseudo-terminal (allowed: 'pty')"
            )
        return one_frame_per_tick(spec)

    def build(self, spec, base_motion, seed, faults, loop_start_s, realtime):
        from drivers.bench_sim import BenchSimRig

        return BenchSimRig(spec, base_motion, seed, faults, loop_start_s, realtime=realtime)


KIND = BenchSimKind()

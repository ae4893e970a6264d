"""``bench``: the real rig, NI-DAQmx analog inputs and torque outputs and the serial gyro/encoder
card. Hardware: no injected faults (it fails by itself), a campaign's runs one at a time after a
confirmation, never on a Dask worker (its devices are this machine's)."""

from __future__ import annotations

from drivers.kinds.serial_rules import one_frame_per_tick
from hil.rig.kind import RigKindBase


class BenchKind(RigKindBase):
    name = "bench"
    summary = "the real rig: NI-DAQmx and the serial card"
    requires = ("daq", "serial")
    refuses = ("plant",)
    hardware = True
    dask = False
    templates = ("bench",)

    def check(self, spec) -> str | None:
        missing = [i for i, c in enumerate(spec.accelerometers.channels) if not c.daq_channel]
        if missing:
            return (
                "a bench rig needs daq_channel on every accelerometer channel; "
                f"missing on accelerometers.channels {missing}"
            )
        return one_frame_per_tick(spec)

    def build(self, spec, base_motion, seed, faults, loop_start_s, realtime):
        from drivers.bench import BenchRig

        return BenchRig(spec)  # the base is the motion platform, run by its own controller


KIND = BenchKind()

"""``simulated``: the software plant (thesis 3.1-3.3's identified model) behind the same
interface as the bench; every injectable fault but the serial card's."""

from __future__ import annotations

from hil.config.faults import CARD_FAULTS, FAULT_KINDS
from hil.rig.kind import RigKindBase


class SimulatedKind(RigKindBase):
    name = "simulated"
    summary = "the software plant (virtual time or the wall clock)"
    requires = ("plant",)
    refuses = ("daq", "serial")
    faults = FAULT_KINDS - CARD_FAULTS
    templates = ("simulated", "simulated-thesis", "simulated-5khz")

    def build(self, spec, base_motion, seed, faults, loop_start_s, realtime):
        from drivers.simulated import SimulatedRig

        return SimulatedRig(spec, base_motion, seed, faults, loop_start_s, realtime=realtime)


KIND = SimulatedKind()

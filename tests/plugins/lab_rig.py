"""``lab-sim``: a rig kind defined outside ``hil/`` (CONTRIBUTING.md's recipe): the software
plant on a lab machine that its owners treat as hardware (a campaign's runs one at a time,
confirmed first, never on a Dask worker), that can inject compute stalls only, and whose
stall limit is at most 50 ms (its own rule)."""

from __future__ import annotations

from hil.rig.kind import RigKindBase


class LabSimKind(RigKindBase):
    name = "lab-sim"
    summary = "the software plant, treated as hardware (a test plug-in)"
    requires = ("plant",)
    refuses = ("daq", "serial")
    faults = frozenset({"compute_stall"})
    hardware = True
    dask = False

    def check(self, spec) -> str | None:
        if spec.safety.max_stall_ms > 50:
            return (
                f"safety.max_stall_ms = {spec.safety.max_stall_ms:g}: a lab-sim rig stops a "
                "stall within 50 ms (allowed: <= 50)"
            )
        return None

    def build(self, spec, base_motion, seed, faults, loop_start_s, realtime):
        from drivers.simulated import SimulatedRig  # the driver: a plug-in may reuse ours

        return SimulatedRig(spec, base_motion, seed, faults, loop_start_s, realtime=realtime)


KIND = LabSimKind()

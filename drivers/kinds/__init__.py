"""The rig kinds the drivers provide, one light module each (the entry points under ``hil.rigs``):
what the kind asks of a rig file, its faults, templates and flags, and its driver, imported when
a rig is built (so ``hil check`` of a rig file imports no numerics)."""

"""The rig interface every rig satisfies (protocol, raw sample, lifecycle, clocks), the one place
that builds a rig from a rig file, and the operator's stop flag."""

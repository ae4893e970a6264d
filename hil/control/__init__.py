"""The control laws, their design from a rig file, the loop model (python-control) and tuning."""

"""Data files into validated models: validation, rig files, disturbance profiles, the motion-
platform envelope and fault plans."""

"""Disturbance profiles (``profiles/disturbances/*.toml``): base motion of the platform in 6 DOF
(thesis 3.5, Table 3.1). One module per kind under :mod:`hil.profiles.kinds` (its schema, its
base motion, its summary), registered under ``hil.profile_kinds``; the loader, the platform
envelope check and the base of every kind (:mod:`hil.profiles.profile`)."""

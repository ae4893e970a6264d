"""Rig adapters: hardware drivers and the software plant, all satisfying :class:`hil.rig.Rig`.

Registered by kind in the ``hil.rigs`` entry-point group; :mod:`hil.rig_factory` looks them up.
"""

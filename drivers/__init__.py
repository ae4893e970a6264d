"""Rig adapters: hardware drivers and the software plant, all satisfying :class:`hil.rig.interface.Rig`.

Registered by kind in the ``hil.rigs`` entry-point group; :mod:`hil.rig.factory` looks them up.
"""

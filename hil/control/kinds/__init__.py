"""The built-in controller kinds, one module each (registered under ``hil.controllers`` in
``pyproject.toml``): the thesis's ``standard``, ``lte``, ``accel-loop`` and ``sdf-lqr``
(2.4), and the beyond-thesis ``dob``, ``dob-ff`` and ``sdf-ff``. What a kind holds:
:mod:`hil.control.kind`."""

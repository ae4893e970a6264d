"""The built-in disturbance-profile kinds, one module each (registered under
``hil.profile_kinds`` in ``pyproject.toml``): ``sinusoid`` and ``sines`` (Table 3.1),
``chirp``, ``random`` and ``recorded``."""

"""Kinds defined outside ``hil/`` as a user's plug-in would be: each a module plus a
registration (an entry point, or a ``register`` call), following CONTRIBUTING.md."""

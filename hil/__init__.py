"""HIL rig software for 2-DOF line-of-sight stabilization benches (thesis: angular-acceleration
assisted stabilization of a 2-DOF gimbal platform).

Importing the package is instant (the version is looked up on first use), so the ``hil`` entry
point installs its stop-signal handlers before anything slow runs (:mod:`hil.cli.entry`).
"""


def __getattr__(name: str):
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("hil-gimbal")
        except PackageNotFoundError:  # running from a source tree that is not installed
            value = "0.0.0+source"
        globals()["__version__"] = value
        return value
    raise AttributeError(f"module 'hil' has no attribute {name!r}")

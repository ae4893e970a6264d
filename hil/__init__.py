"""HIL rig software for 2-DOF line-of-sight stabilization benches (thesis: angular-acceleration
assisted stabilization of a 2-DOF gimbal platform).

Importing the package is instant (the version is looked up on first use), so the ``hil`` entry
point installs its stop-signal handlers before anything slow runs (:mod:`hil.cli.entry`).
"""


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("hil-gimbal")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "0.0.0+source"


_LAZY = {"__version__": _version}  # module attributes looked up on first use


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'hil' has no attribute {name!r}")
    value = globals()[name] = _LAZY[name]()
    return value

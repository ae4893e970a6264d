"""HIL rig software for 2-DOF line-of-sight stabilization benches (thesis: angular-acceleration
assisted stabilization of a 2-DOF gimbal platform)."""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("hil-gimbal")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+source"

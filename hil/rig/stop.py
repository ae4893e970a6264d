"""Operator stop requests: SIGINT, SIGTERM and SIGHUP set a flag; they never raise into the loop.

The ``hil`` entry point installs :func:`install` before it imports anything else, so a signal at
any moment of a command's life is kept, not swallowed (an exception raised from a signal
handler inside a library callback - numba's cache, a Zenoh thread - can be "ignored" and lost).
The scheduler reads :func:`cell` before arming and after every tick's wait; code outside the
loop calls :func:`check` at the points where stopping is safe.

Commands that touch no rig (``design``, ``report``, ...) call :func:`interruptible`: from then
on a signal also raises ``KeyboardInterrupt`` there, which the CLI turns into one line and exit
130. In campaign worker processes the flag is a byte of shared memory (:func:`install` with
``shared``), so the parent's stop reaches every run in flight.
"""

from __future__ import annotations

import signal
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_state: dict[str, Any] = {"cell": bytearray(1), "raise": False}


class StopRequested(Exception):
    """A stop request was seen at a point where nothing is armed (the caller exits 130)."""

    def __init__(self, signum: int, where: str) -> None:
        self.signum = signum
        self.where = where
        super().__init__(f"stopped by {signal_name(signum)} {where}; nothing was armed")

    def __reduce__(self):
        return (type(self), (self.signum, self.where))


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _handler(signum, frame) -> None:
    cell = _state["cell"]
    if not cell[0]:
        cell[0] = signum
    if _state["raise"]:
        raise KeyboardInterrupt


def install(shared=None) -> None:
    """Route SIGINT/SIGTERM/SIGHUP to the flag. ``shared``: a one-byte writable buffer (shared
    memory) to use as the flag instead of this process's own."""
    if shared is not None:
        _state["cell"] = shared
    for s in SIGNALS:
        try:
            signal.signal(s, _handler)
        except ValueError:  # not the main thread: the caller's handlers stay
            return


def interruptible() -> None:
    """For commands that drive no rig: a signal raises ``KeyboardInterrupt`` as well (at once
    if one came already)."""
    _state["raise"] = True
    if _state["cell"][0]:
        raise KeyboardInterrupt


def flag_only() -> None:
    """For commands that drive a rig: a signal only sets the flag (the default)."""
    _state["raise"] = False


def cell():
    """The one-element flag: 0, or the number of the first stop signal."""
    return _state["cell"]


def requested() -> int:
    return _state["cell"][0]


def request(signum: int = signal.SIGTERM) -> None:
    """Ask for a stop from code (a test, the campaign runner on a worker failure)."""
    if not _state["cell"][0]:
        _state["cell"][0] = signum


def check(where: str) -> None:
    """Raise :class:`StopRequested` if a stop was requested (call only where nothing is armed)."""
    signum = _state["cell"][0]
    if signum:
        raise StopRequested(signum, where)


def clear() -> None:
    """Forget a request (a new command in the same process: tests, the campaign runner)."""
    _state["cell"][0] = 0
    _state["raise"] = False

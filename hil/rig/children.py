"""Worker processes that never outlive the command that started them.

Every process of ours (campaign pool workers, report figure workers, Dask local workers) calls
:func:`die_with_parent` first: the kernel sends it a signal when its parent dies, even by
``kill -9`` (Linux ``prctl(PR_SET_PDEATHSIG)``), and a watcher thread backs that up (and covers a
parent that died before the call). The parent stops them on an operator stop; see
:func:`hil.campaign.runner` and :mod:`hil.campaign.report`.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable

PR_SET_PDEATHSIG = 1


def die_with_parent(
    parent_pid: int, sig: int = signal.SIGKILL, on_orphan: Callable[[], None] | None = None
) -> None:
    """Ask the kernel for ``sig`` when this process's parent dies; a daemon thread checks the
    parent every 0.5 s too and then calls ``on_orphan`` (default: exit at once, code 3)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(sig))
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
    threading.Thread(
        target=_watch, args=(parent_pid, on_orphan), daemon=True, name="hil-parent-watch"
    ).start()


def _watch(parent_pid: int, on_orphan: Callable[[], None] | None) -> None:
    while os.getppid() == parent_pid:
        time.sleep(0.5)
    if on_orphan is not None:
        on_orphan()
    os._exit(3)


def plain_worker(parent_pid: int) -> None:
    """A worker that holds nothing to stop safely (figures, analyses): dies with its parent,
    and SIGINT/SIGTERM/SIGHUP end it at once (the parent's stop-flag handlers, inherited by a
    fork, would only set a flag nobody reads there)."""
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, signal.SIG_DFL)
    die_with_parent(parent_pid)

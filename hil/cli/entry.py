"""The ``hil`` console script. It routes the stop signals to the flag (:mod:`hil.rig.stop`) before
it imports the CLI, whose imports (numpy, scipy, numba, zenoh) take seconds: a SIGINT or
SIGTERM during them is kept and honoured, never lost.

A command stopped by a signal before anything was armed (exit 130) has closed what it opened on
its way out (the fit its workers, a run its log) and printed its one line; the interpreter's own
teardown after that (atexit joins of pool threads, freeing numba's and LLVM's modules) took
0.7-1.0 s beside two CPU hogs, longer than the second an operator's stop may take, so the
process ends there at once (``os._exit``, after flushing stdout and stderr)."""

import os
import sys

from hil.rig import stop


def main() -> None:
    stop.install()
    from hil.cli.main import main as cli

    try:
        cli()
    except SystemExit as exc:
        if exc.code == 130 and stop.requested():
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (OSError, ValueError):
                    pass
            os._exit(130)
        raise


if __name__ == "__main__":
    main()

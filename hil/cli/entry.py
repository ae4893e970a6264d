"""The ``hil`` console script. It routes the stop signals to the flag (:mod:`hil.rig.stop`) before
it imports the CLI, whose imports (numpy, scipy, numba, zenoh) take seconds: a SIGINT or
SIGTERM during them is kept and honoured, never lost."""

from hil.rig import stop


def main() -> None:
    stop.install()
    from hil.cli.main import main as cli

    cli()


if __name__ == "__main__":
    main()

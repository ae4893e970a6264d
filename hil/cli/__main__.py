"""``python -m hil.cli``: the same as the ``hil`` console script."""

from hil.cli.entry import main

main()

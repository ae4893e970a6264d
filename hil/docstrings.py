"""Shared numpydoc parameter entries, filled into docstrings once (as scipy's ``doccer`` does).

A module declares the entries its functions share and decorates each function whose docstring
holds ``%(key)s`` placeholders (a literal percent sign is written ``%%``)::

    _PARAMETERS = {"axis": "axis : {'az', 'el'}\\n    The axis."}

    @filled(_PARAMETERS)
    def f(axis):
        '''...

        Parameters
        ----------
        %(axis)s
        '''
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable
from typing import TypeVar

F = TypeVar("F", bound=Callable)


def filled(entries: dict[str, str]) -> Callable[[F], F]:
    """A decorator that puts ``entries`` into its function's docstring, each entry's lines
    indented as the placeholder's."""

    def fill(fn: F) -> F:
        doc = fn.__doc__ or ""
        out = {}
        for key, text in entries.items():
            marker = f"%({key})s"
            at = doc.find(marker)
            if at < 0:
                continue
            indent = doc[doc.rfind("\n", 0, at) + 1 : at]
            out[key] = textwrap.indent(textwrap.dedent(text).strip(), indent)[len(indent) :]
        fn.__doc__ = doc % {k: out.get(k, "") for k in entries}
        return fn

    return fill

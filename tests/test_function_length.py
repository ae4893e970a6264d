"""No function in ``hil/`` or ``drivers/`` is over 80 lines (its ``def`` to its last line, the
docstring included): a longer one is several jobs, and each gets a name."""

from __future__ import annotations

import ast

from .conftest import ROOT

MAX_LINES = 80


def test_no_function_is_over_80_lines():
    long = []
    files = sorted((ROOT / "hil").rglob("*.py")) + sorted((ROOT / "drivers").rglob("*.py"))
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines})")
    assert len(files) > 100
    assert not long, long

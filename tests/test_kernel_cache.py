"""A cached kernel that calls a kernel of another file follows that file's changes
(hil.kernel_cache.drop_if_stale; numba alone keeps the caller's cached code)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

from tests.conftest import ROOT

CALLER = """
from numba import njit
from callee import f
from hil.kernel_cache import drop_if_stale

@njit(cache=True)
def g(x):
    return f(x) * 2.0

{drop}
print(g(1.0))
"""


def _run(folder) -> str:
    env = dict(os.environ, PYTHONPATH=f"{folder}{os.pathsep}{ROOT}")
    env.pop("NUMBA_CACHE_DIR", None)  # the cache beside the files, in the test's folder
    res = subprocess.run(
        [sys.executable, str(folder / "caller.py")], env=env, capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    return res.stdout.strip()


def _change_callee(folder, add: str) -> None:
    (folder / "callee.py").write_text(
        f"from numba import njit\n\n@njit(cache=True)\ndef f(x):\n    return x + {add}\n"
    )


def test_a_caller_compiles_again_when_its_callee_changes(tmp_path):
    # (without the stamp numba 0.68 printed 4.0 the second time too: the caller's old code)
    drop = (
        "drop_if_stale((g,), (str(__import__('pathlib').Path(__file__).with_name('callee.py')),))"
    )
    (tmp_path / "caller.py").write_text(textwrap.dedent(CALLER.format(drop=drop)))
    _change_callee(tmp_path, "1.0")
    assert _run(tmp_path) == "4.0"
    _change_callee(tmp_path, "10.0")
    assert _run(tmp_path) == "22.0"
    assert _run(tmp_path) == "22.0"  # and from the new cache after that

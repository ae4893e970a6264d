"""docs/architecture.md and CONTRIBUTING.md name modules, objects and files that exist: every
dotted ``hil.*`` / ``drivers.*`` name resolves (a module, then attributes) and every path to a
``.py`` file or folder of ours is there. The recipes' own examples of a new file (``my_*``) and
the entry-point group names are not modules."""

from __future__ import annotations

import importlib
import re

import pytest

from hil.config.registry import CONTROLLER_GROUP, PROFILE_GROUP, RIG_GROUP

from .conftest import ROOT

DOCS = ("docs/architecture.md", "CONTRIBUTING.md")
GROUPS = {CONTROLLER_GROUP, RIG_GROUP, PROFILE_GROUP}
DOTTED = re.compile(r"\b((?:hil|drivers)(?:\.[A-Za-z_][A-Za-z0-9_]*)+)")
PATH = re.compile(
    r"(?<![/\w])((?:hil|drivers|tests|tools|profiles|docs)/[A-Za-z0-9_./-]*[A-Za-z0-9_/])"
)


def _resolves(name: str) -> bool:
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:n]))
        except ImportError:
            continue
        try:
            for attr in parts[n:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False


@pytest.mark.parametrize("doc", DOCS)
def test_every_named_module_and_object_exists(doc):
    text = (ROOT / doc).read_text()
    names = {m.rstrip(".") for m in DOTTED.findall(text)} - GROUPS
    names = {n for n in names if "my_" not in n}
    assert len(names) > 10, names  # the docs do name the modules
    missing = sorted(n for n in names if not _resolves(n))
    assert not missing, f"{doc} names what the code does not have: {missing}"


@pytest.mark.parametrize("doc", DOCS)
def test_every_named_file_exists(doc):
    text = (ROOT / doc).read_text()
    paths = {p.rstrip("/.") for p in PATH.findall(text) if "my_" not in p and "<" not in p}
    assert paths, doc
    missing = sorted(p for p in paths if not (ROOT / p).exists())
    assert not missing, f"{doc} names files that are not there: {missing}"

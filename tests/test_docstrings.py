"""The numerics API documents itself as python-control does (``control/tests/docstrings_test.py``):
every public function of these modules has a numpydoc ``Parameters`` section naming each of its
parameters, and a ``Returns`` section when it returns something."""

import importlib
import inspect

import pytest
from numpydoc.docscrape import FunctionDoc

NUMERICS_API = (
    "hil.control.loop_model",
    "hil.control.tuning",
    "hil.estimation.kinematics",
    "hil.estimation.filter_analysis",
)


def public_functions():
    for name in NUMERICS_API:
        module = importlib.import_module(name)
        for fname, fn in vars(module).items():
            if inspect.isfunction(fn) and fn.__module__ == name and not fname.startswith("_"):
                yield pytest.param(fn, id=f"{name}.{fname}")


@pytest.mark.parametrize("fn", list(public_functions()))
def test_public_function_documents_its_parameters_and_result(fn):
    assert fn.__doc__, "no docstring"
    doc = FunctionDoc(fn)
    documented = set()
    for p in doc["Parameters"]:
        documented.update(n.strip().lstrip("*") for n in p.name.split(","))
    sig = inspect.signature(fn)
    params = {n for n, p in sig.parameters.items() if n not in ("self", "cls")}
    assert params <= documented, f"not in Parameters: {sorted(params - documented)}"
    assert documented <= params, f"documented but not parameters: {sorted(documented - params)}"
    if sig.return_annotation not in ("None", None, inspect.Signature.empty):
        assert doc["Returns"], "no Returns section"
    assert doc["Summary"], "no one-line summary"


def test_the_check_sees_a_missing_parameter():
    # the test above can fail: a function whose docstring forgets a parameter is caught
    def f(a, b):
        """Sum.

        Parameters
        ----------
        a : float
            One.
        """

    with pytest.raises(AssertionError, match="not in Parameters"):
        test_public_function_documents_its_parameters_and_result(f)


def test_shared_entries_are_filled_at_the_placeholders_indentation():
    from hil.docstrings import filled

    @filled({"axis": "axis : {'az', 'el'}\n    The axis.", "unused": "x : int\n    Not here."})
    def f(axis):
        """Within 2 %% of the truth.

        Parameters
        ----------
        %(axis)s
        """

    assert f.__doc__.splitlines()[4:6] == ["        axis : {'az', 'el'}", "            The axis."]
    assert f.__doc__.startswith("Within 2 % of the truth.")
    assert [p.name for p in FunctionDoc(f)["Parameters"]] == ["axis"]

"""The shipped data files, mutated (keys deleted, duplicated under other names, retyped; NaN,
infinite, huge, negative, zero and tiny leaves): ``hil check`` on each, and a 1 s run on each
rig, profile and fault plan that passes, end in exit 0, 2 or 3 - never a traceback (the
commands run with HIL_DEBUG set, so an unexpected exception reaches this test), never a hang
(each run is stopped through the operator's flag after RUN_BUDGET_S).

Examples per file kind: HIL_FUZZ_EXAMPLES (default 130, four kinds: 520 cases a CI run, the same
ones every run; with the variable set, new random ones each run).
"""

import copy
import math
import os
import shutil
import threading
import tomllib
from pathlib import Path

import pytest
import tomlkit
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hil.rig import stop as hil_stop
from hil.cli.main import main
from tests.conftest import PROFILES

EXAMPLES = int(os.environ.get("HIL_FUZZ_EXAMPLES", "130"))
RUN_BUDGET_S = 20.0
SOURCES = {
    "rig": [PROFILES / "rigs" / f"{n}.toml" for n in ("simulated", "bench-sim", "bench")],
    "profile": [
        PROFILES / "disturbances" / f"{n}.toml"
        for n in (
            "yaw-1hz",
            "ship-motion-sines",
            "yaw-chirp-1-20hz",
            "yaw-random-0.2-3hz",
            "recorded-vehicle-yaw-pitch",
        )
    ],
    "campaign": [PROFILES / "campaigns" / f"{n}.toml" for n in ("smoke", "thesis-simulation")],
}
FAULTS = """
[[faults]]
kind = "encoder_jump"
axis = "el"
offset_deg = 2.0
start_s = 0.5
[[faults]]
kind = "noise_burst"
signal = "gyro"
factor = 5.0
start_s = 0.2
end_s = 0.6
[[faults]]
kind = "channel_stuck"
channel = 3
start_s = 0.3
[[faults]]
kind = "delay_step"
delay_s = 0.002
start_s = 0.1
"""
LEAVES = {
    "nan": math.nan,
    "inf": math.inf,
    "-inf": -math.inf,
    "huge": 1e300,
    "negative": -1.0,
    "zero": 0,
    "tiny": 1e-300,
    "big-int": 2**62,
    "string": "x",
    "empty-string": "",
    "true": True,
    "list": [1.0, 2.0],
    "empty-list": [],
    "table": {"a": 1},
}
COUNT = {"cases": 0, "runs": 0}


def _paths(node, prefix=()):
    """Every (path) to a value in the document: table keys and list indices."""
    items = (
        node.items()
        if isinstance(node, dict)
        else enumerate(node)
        if isinstance(node, list)
        else ()
    )
    for k, v in items:
        yield prefix + (k,)
        yield from _paths(v, prefix + (k,))


def _parent(doc, path):
    for k in path[:-1]:
        doc = doc[k]
    return doc


@st.composite
def mutations(draw, base: dict):
    doc = copy.deepcopy(base)
    if draw(st.integers(0, 9)) < 4:  # near-valid: one number scaled, as a mistyped value is
        paths = [
            p
            for p in _paths(doc)
            if isinstance(_parent(doc, p)[p[-1]], (int, float))
            and not isinstance(_parent(doc, p)[p[-1]], bool)
        ]
        if paths:
            path = draw(st.sampled_from(paths))
            parent, key = _parent(doc, path), path[-1]
            factor = draw(st.sampled_from([0.5, 0.9, 1.1, 2.0, 10.0]))
            parent[key] = (
                parent[key] * factor
                if isinstance(parent[key], float)
                else int(parent[key] * factor)
            )
            return doc
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(doc))
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = _parent(doc, path), path[-1]
        value = parent[key]
        numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
        # half the mutations keep a number a number (scaled, sign flipped): odd but often
        # valid plants, limits and profiles, so the 1 s runs see them too
        op = draw(
            st.sampled_from(["scale"] * 8 + ["delete", "duplicate"] + list(LEAVES))
            if numeric
            else st.sampled_from(["delete", "duplicate"] + list(LEAVES))
        )
        if op == "scale":
            factor = draw(st.sampled_from([0.0, 0.01, 0.5, 2.0, 10.0, 1000.0, -1.0]))
            parent[key] = (
                type(value)(value * factor) if isinstance(value, float) else int(value * factor)
            )
        elif op == "delete":
            del parent[key]
        elif op == "duplicate":
            if isinstance(parent, dict):
                parent[f"{key}_copy"] = copy.deepcopy(parent[key])
            else:
                parent.append(copy.deepcopy(parent[key]))
        else:
            parent[key] = copy.deepcopy(LEAVES[op])
    return doc


def _write(doc: dict, path: Path) -> None:
    try:
        text = tomlkit.dumps(doc)
        tomllib.loads(text)
    except Exception:  # noqa: BLE001 - a shape TOML cannot hold: the file is garbage instead
        text = "this = is [not\n" + repr(doc)[:2000]
    path.write_text(text)


def _invoke(args: list[str]):
    """One command in this process with the debug flag on: an unexpected exception comes
    back as ``result.exception`` instead of the one-line message."""
    timer = threading.Timer(RUN_BUDGET_S, hil_stop.request)  # the operator gives up: stop
    timer.start()
    try:
        res = CliRunner(env={"HIL_DEBUG": "1"}).invoke(main, args, catch_exceptions=True)
    finally:
        timer.cancel()
        hil_stop.clear()
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise AssertionError(f"hil {' '.join(args)}: traceback\n{res.output}") from res.exception
    assert res.exit_code in (0, 2, 3), (args, res.exit_code, res.output)
    return res


def _case(kind: str, source: Path, doc: dict, work: Path) -> None:
    COUNT["cases"] += 1
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    if kind == "profile" and (source.parent / "recorded").is_dir():
        shutil.copytree(source.parent / "recorded", work / "recorded")
    target = work / (source.name if kind != "faults" else "plan.toml")
    _write(doc, target)
    check = _invoke(
        ["check", str(target)] + (["--rig", str(SOURCES["rig"][0])] if kind == "faults" else [])
    )
    if check.exit_code != 0 or kind == "campaign":
        return
    COUNT["runs"] += 1
    log = str(work / "run.mcap")
    run = ["run", "--axis", "az", "--duration", "1", "--settle", "0.2", "--log", log]
    if kind == "rig":
        _invoke(run + ["--rig", str(target), "--profile", "yaw-1hz"])
    elif kind == "profile":
        _invoke(run + ["--profile", str(target), "--allow-envelope"])
    else:
        _invoke(run + ["--profile", "yaw-1hz", "--faults", str(target)])


FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize="HIL_FUZZ_EXAMPLES" not in os.environ,
    suppress_health_check=list(HealthCheck),
    database=None,
)


@pytest.mark.parametrize("kind", ["rig", "profile", "campaign", "faults"])
def test_mutated_files_end_in_exit_0_2_or_3(kind, tmp_path):
    bases = (
        [tomllib.loads(FAULTS)]
        if kind == "faults"
        else [tomllib.loads(p.read_text()) for p in SOURCES[kind]]
    )
    sources = [tmp_path / "plan.toml"] if kind == "faults" else SOURCES[kind]

    @FUZZ
    @given(
        st.integers(0, len(bases) - 1).flatmap(lambda i: st.tuples(st.just(i), mutations(bases[i])))
    )
    def fuzz(case):
        i, doc = case
        _case(kind, sources[i], doc, tmp_path / "case")

    fuzz()


def test_the_fuzzer_ran_enough_cases():
    # runs after the four kinds above (pytest keeps file order): >= 500 cases in a CI run
    if EXAMPLES >= 125:
        assert COUNT["cases"] >= 4 * EXAMPLES * 0.95, COUNT
    print(f"fuzzed {COUNT['cases']} files, {COUNT['runs']} of them also run for 1 s")

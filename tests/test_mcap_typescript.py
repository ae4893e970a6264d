"""The run log's events topic read by the official TypeScript MCAP reader (``@mcap/core``, what
Foxglove's web app uses), through ``tools/mcap-ts/read-events.mjs``: the same events, levels and
log times as the Python reader, on a clean, a faulted and a wall-clock run."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest
from mcap.reader import make_reader

from tests.conftest import ROOT, invoke_hil, wall_clock_rig

TS = ROOT / "tools" / "mcap-ts"


@pytest.fixture(scope="module")
def ts_reader(tmp_path_factory):
    """The reader script with its pinned packages (package-lock.json) installed by ``npm ci``
    into a temporary folder (nothing is written into the checkout)."""
    if not (shutil.which("node") and shutil.which("npm")):
        pytest.skip("needs Node.js and npm (apt-get install nodejs npm)")
    folder = tmp_path_factory.mktemp("mcap-ts")
    for name in ("package.json", "package-lock.json", "read-events.mjs"):
        shutil.copy(TS / name, folder / name)
    res = subprocess.run(
        ["npm", "ci", "--no-audit", "--no-fund"],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=300,
    )
    if res.returncode:
        pytest.skip(f"npm ci failed (no registry?): {res.stderr.strip()[-300:]}")
    return folder / "read-events.mjs"


def _python_events(path):
    with open(path, "rb") as fh:
        return [
            (m.log_time, json.loads(m.data)["level"], json.loads(m.data)["message"])
            for _s, _c, m in make_reader(fh).iter_messages(topics=["/hil/events"])
        ]


def _ts(script, path):
    res = subprocess.run(
        ["node", str(script), str(path)], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


@pytest.mark.parametrize("kind", ["clean", "fault", "wall-clock"])
def test_the_typescript_reader_decodes_the_events_topic(ts_reader, tmp_path, kind):
    log = tmp_path / f"{kind}.mcap"
    args = ["run --axis az --profile yaw-1hz --duration 2 --log", log]
    if kind == "fault":
        plan = tmp_path / "plan.toml"
        plan.write_text('[[faults]]\nkind = "driver_exception"\nstart_s = 0.5\n')
        args += ["--faults", plan]
    if kind == "wall-clock":
        args += ["--realtime --no-fifo --rig", wall_clock_rig(tmp_path)]
    res = invoke_hil(*args)
    assert res.exit_code == (3 if kind == "fault" else 0), res.output
    out = _ts(ts_reader, log)
    assert out["schema"] == {"name": "foxglove.Log", "encoding": "jsonschema"}
    assert out["message_encoding"] == "json"
    ts = [(int(e["log_time"]), e["level"], e["message"]) for e in out["events"]]
    assert ts == _python_events(log) and len(ts) == 3
    assert ts[-1][1] == (4 if kind == "fault" else 2)  # the fault is an error on the timeline
    with open(log, "rb") as fh:  # every tick message, the same count as the Python reader's
        ticks = sum(1 for _ in make_reader(fh).iter_messages(topics=["/hil/tick"]))
    assert out["ticks"] == ticks > 400
    if kind == "wall-clock":
        assert ts[0][0] > 1.6e18  # Unix ns (after 2020), not run time

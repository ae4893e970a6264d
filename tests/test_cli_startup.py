"""The CLI answers at once: ``hil --help`` imports no numerics, light commands none of the heavy
libraries, and the lazily listed commands say what the commands themselves say."""

from __future__ import annotations

import json
import signal
import subprocess
import sys

import click
import pytest

from hil.cli.main import COMMANDS, main

from .conftest import ROOT

PROBE = """
import sys
from hil.cli.main import main
try:
    main({args!r})
except SystemExit:
    pass
heavy = [m for m in ("numpy", "scipy", "numba", "zenoh", "control", "matplotlib", "filterpy")
         if m in sys.modules]
print("HEAVY", heavy, file=sys.stderr)
"""


def _heavy(args: list[str]) -> list[str]:
    r = subprocess.run(
        [sys.executable, "-c", PROBE.format(args=args)], cwd=ROOT, capture_output=True, text=True
    )
    line = [x for x in r.stderr.splitlines() if x.startswith("HEAVY")][-1]
    return json.loads(line[6:].replace("'", '"'))


def test_help_imports_no_numerics():
    assert _heavy(["--help"]) == []


def test_check_and_profiles_import_no_scipy_numba_zenoh_or_plotting():
    for args in (["check", "profiles/rigs/simulated.toml"], ["profiles", "--json"]):
        heavy = _heavy(args)
        assert set(heavy) <= {"numpy"}, (args, heavy)


def test_the_listed_help_is_each_commands_own():
    ctx = click.Context(main)
    for name, (_module, _attr, text) in COMMANDS.items():
        cmd = main.get_command(ctx, name)
        assert cmd is not None and cmd.name == name
        assert cmd.get_short_help_str(limit=300) == text, name


def test_check_json_reports_every_file_and_its_problems(tmp_path):
    from click.testing import CliRunner

    bad = tmp_path / "bad.toml"
    bad.write_text(
        (ROOT / "profiles/rigs/simulated.toml")
        .read_text()
        .replace("mass_kg = 4.0", "mass_kg = -4.0", 1)
    )
    good = str(ROOT / "profiles/rigs/simulated.toml")
    res = CliRunner().invoke(main, ["check", good, str(bad), "--json"])
    assert res.exit_code == 2
    doc = json.loads(res.stdout.splitlines()[-1])
    assert doc["ok"] is False and [f["ok"] for f in doc["files"]] == [True, False]
    assert doc["files"][0]["kind"] == "rig" and "simulated rig" in doc["files"][0]["what"]
    assert any("mass_kg" in p for p in doc["files"][1]["problems"])
    res = CliRunner().invoke(main, ["check", good, "--json"])
    assert res.exit_code == 0 and json.loads(res.stdout)["ok"] is True


def test_report_json_names_the_report_or_the_error(tmp_path):
    from click.testing import CliRunner

    res = CliRunner().invoke(main, ["report", str(tmp_path), "--json"])
    assert res.exit_code == 2
    assert "no results.json" in json.loads(res.stdout.splitlines()[0])["error"]


def test_with_json_an_error_is_json_too(tmp_path):
    """``hil run --profile yaw-1hzz --json`` used to answer in plain text."""
    from click.testing import CliRunner

    res = CliRunner().invoke(main, ["run", "--axis", "az", "--profile", "yaw-1hzz", "--json"])
    assert res.exit_code == 2
    doc = json.loads(res.stdout.splitlines()[0])
    assert "no profile named 'yaw-1hzz'" in doc["error"] and doc["exit_code"] == 2
    assert doc["file"].endswith("yaw-1hzz.toml") and doc["problems"]
    res = CliRunner().invoke(main, ["check", str(tmp_path / "missing.toml"), "--json"])
    assert res.exit_code == 2 and json.loads(res.stdout.splitlines()[-1])["ok"] is False


def test_no_command_prints_a_traceback_on_a_bad_argument_or_a_missing_file(tmp_path):
    from click.testing import CliRunner

    missing = str(tmp_path / "missing.toml")
    bad_zenoh = tmp_path / "bad.json5"
    bad_zenoh.write_text("{ not json5 :::\n")
    bad_zenoh = str(bad_zenoh)
    cases = [
        ["run", "--axis", "az", "--profile", missing],
        ["run", "--rig", missing, "--axis", "az", "--profile", "yaw-1hz"],
        ["campaign", missing],
        ["check", missing],
        ["design", "--rig", missing],
        ["identify", "sweep", "--axis", "az", "--rig", missing],
        ["identify", "noise", "--rig", missing],
        ["identify", "friction", "--axis", "el", "--rig", missing],
        ["report", str(tmp_path)],
        ["replay", missing],
        ["salvage", missing],
        ["analyze", "filter", "--q", "-1"],
        ["bench", "realtime", "--duration", "-5"],
        ["monitor", "--duration", "x"],
        ["profiles", "--bogus"],
        ["bridge", "foxglove", "--port", "70000"],
        ["bridge", "foxglove", "--config", missing],
        ["abort", "--config", missing],
        # a Zenoh config that does not parse: "internal error", exit 3, before the fix
        ["monitor", "--once", "--config", bad_zenoh],
        ["bridge", "foxglove", "--config", bad_zenoh, "--duration", "1"],
        ["abort", "--config", bad_zenoh],
    ]
    for args in cases:
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 2, (args, res.exit_code, res.output)
        assert (
            "Traceback" not in res.output
            and res.exception is None
            or isinstance(res.exception, SystemExit)
        ), (args, res.output)


def test_monitor_json_without_once_streams_json_lines():
    """It used to print nothing and never exit; now one object per update until --duration."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = subprocess.run(
        [sys.executable, "-m", "hil.cli", "monitor", "--json", "--duration", "1.2"]
        + ["--rig-id", "nobody", "--connect", f"tcp/127.0.0.1:{port}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    lines = [json.loads(x) for x in r.stdout.splitlines()]
    assert len(lines) >= 2
    assert all(
        x["status"]["state"] == "offline" and x["az"]["error_std_urad"] is None for x in lines
    )


def test_the_first_run_announces_the_kernel_compile_once(tmp_path):
    import os
    import subprocess
    import sys

    from tests.conftest import ROOT

    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    argv = [sys.executable, "-m", "hil.cli", "run", "--axis", "az", "--profile", "yaw-1hz"]
    argv += ["--duration", "1.5", "--log", str(tmp_path / "r.mcap")]
    first = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    lines = first.stderr.splitlines()
    assert lines[0] == "compiling kernels, first run only, ~30 s ..."
    assert lines[1].startswith("kernels ready (")
    again = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and "compiling" not in again.stderr
    assert list((tmp_path / "cache" / "hil").glob("kernels-*.ok"))


def _on_a_terminal(argv, timeout_s=300.0) -> tuple[int, str]:
    """Run ``hil ARGV`` with stdout and stderr on a pseudo-terminal, as an operator would;
    (exit code, everything it showed)."""
    import os
    import pty
    import subprocess
    import sys
    import time

    from tests.conftest import ROOT

    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil.cli", *argv], cwd=ROOT, stdout=slave, stderr=slave
    )
    os.close(slave)
    shown = b""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        shown += chunk
    os.close(master)
    return proc.wait(timeout=60), shown.decode(errors="replace")


def test_long_commands_show_progress_on_a_terminal_only(tmp_path):
    code, shown = _on_a_terminal(
        ["identify", "noise", "--duration", "4", "--out", str(tmp_path / "n")]
    )
    assert code == 0, shown
    assert "identify noise (4 s at rest)" in shown  # the spinner's label, while it works
    assert "% of the ticks" in shown  # and how far it has got
    assert "Ljung-Box" in shown  # then the result
    import subprocess
    import sys

    from tests.conftest import ROOT

    piped = subprocess.run(
        [sys.executable, "-m", "hil.cli", "identify", "noise", "--duration", "4"]
        + ["--out", str(tmp_path / "m")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert piped.returncode == 0 and "at rest" not in piped.stderr  # a script: the result only


def test_design_shows_which_design_and_how_far_on_a_terminal():
    code, shown = _on_a_terminal(
        ["design", "--tune", "--axis", "el", "--controller", "accel-loop", "--evaluations", "10"]
    )
    assert code == 0, shown
    assert "hil design --tune: el accel-loop" in shown and "loop-model evaluations" in shown
    assert "accel-loop" in shown.rsplit("evaluations", 1)[-1]  # then the table
    code, shown = _on_a_terminal(["design", "--axis", "az"])
    assert code == 0 and "hil design: margins and predicted errors: az" in shown, shown


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_stop_while_the_kernels_compile_exits_130_at_once_and_leaves_no_process(tmp_path, sig):
    """A cold numba cache (NUMBA_CACHE_DIR of the test's own): the stop comes while the kernels
    compile (numba holds its interpreter for seconds); nothing was armed, so 130, within 2 s
    (the issue's bound on a quiet machine; the compile itself takes 24-42 s), and the compiling
    child is gone with it."""
    import os
    import subprocess
    import sys
    import time

    from tests.conftest import ROOT

    env = dict(
        os.environ,
        XDG_CACHE_HOME=str(tmp_path / "cache"),
        NUMBA_CACHE_DIR=str(tmp_path / "numba"),
    )
    argv = [sys.executable, "-m", "hil.cli", "run", "--axis", "az", "--profile", "yaw-1hz"]
    argv += ["--duration", "1.5", "--log", str(tmp_path / "r.mcap")]
    proc = subprocess.Popen(
        argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    line = proc.stderr.readline()  # the announcement: the child is compiling now
    assert line.startswith("compiling kernels"), line
    time.sleep(1.0)
    children = subprocess.run(
        ["pgrep", "-P", str(proc.pid)], capture_output=True, text=True
    ).stdout.split()
    assert children, "no compiling child"
    t0 = time.monotonic()
    proc.send_signal(sig)
    _out, err = proc.communicate(timeout=60)
    took = time.monotonic() - t0
    assert proc.returncode == 130, err
    assert "while compiling kernels" in err and "nothing was armed" in err
    assert took < 2.0, took
    time.sleep(0.5)
    for pid in children:
        assert not os.path.exists(f"/proc/{pid}") or "zombie" in _state(pid), pid
    assert not (tmp_path / "r.mcap").exists()


def _state(pid: str) -> str:
    try:
        with open(f"/proc/{pid}/status") as fh:
            return fh.read().lower()
    except OSError:
        return "zombie"


@pytest.mark.parametrize(
    "argv, code",
    [
        # nothing armed: a design is computation only
        (["design", "--tune", "--controller", "dob", "--axis", "az"], 130),
        # the rig is armed once the procedure runs: a safe stop
        (["identify", "sweep", "--axis", "az", "--points", "400"], 3),
    ],
)
def test_a_stop_of_a_long_command_ends_it_within_2_s(tmp_path, argv, code):
    import os
    import subprocess
    import sys
    import time

    from tests.conftest import ROOT

    env = dict(os.environ, HIL_RUNS=str(tmp_path))
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil.cli", *argv],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(6.0)  # imports done, the work under way (each takes minutes)
    assert proc.poll() is None, proc.communicate()
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=60)
    took = time.monotonic() - t0
    assert proc.returncode == code, err
    assert took < 2.0, took
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err

"""``docs/bench-bring-up.md`` on ``bench-sim.toml``: every command of the guide, verbatim, by
``tools/bring_up_check.py`` (the ones that take more than ~15 s - ``design --tune``, the 40-run
campaign, the sweeps (tests/test_identify.py runs them as such) and the fit with its check
(tests/test_fit.py fits the same runs) - are left out here; run the tool without --skip-long for
the whole sequence)."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.conftest import ROOT


def test_every_bring_up_command_runs_on_bench_sim(tmp_path):
    res = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools" / "bring_up_check.py"),
            "--skip-long",
            "--json",
            "--work",
            str(tmp_path / "bring-up"),
        ],  # fmt: skip
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    out = json.loads(res.stdout)
    assert res.returncode == 0 and out["failed"] == 0, out["results"]
    ran = [r for r in out["results"] if r["exit"] == 0 and r["last"] != "(set)"]
    commands = " | ".join(r["command"] for r in ran)
    for step in ("hil rig new", "hil check", "identify noise", "identify friction"):
        assert step in commands
    assert "hil run" in commands and "smoke.toml" in commands
    skipped = [r["command"] for r in out["results"] if r["exit"] is None]
    long = ("sweep", "sweep", "--tune", "thesis-exp", "sweep", "sweep", "hil fit", "fit --check")
    assert len(skipped) == len(long), skipped
    assert all(k in c for c, k in zip(skipped, long)), skipped
    for step in ("--log runs/fit/friction-el.mcap", "--log runs/fit/held-sdf-lqr-el.mcap"):
        assert step in commands  # the fit step's recordings run (tests/test_fit.py fits them)


def test_rig_new_writes_a_checked_copy_and_never_overwrites(tmp_path):
    from click.testing import CliRunner

    from hil.cli.main import main

    out = tmp_path / "mine.toml"
    res = CliRunner().invoke(main, ["rig", "new", "--from", "bench-sim", str(out)])
    assert res.exit_code == 0, res.output
    text = out.read_text()
    assert text.startswith("# Your rig file, from bench-sim.toml")
    assert text.endswith((ROOT / "profiles" / "rigs" / "bench-sim.toml").read_text())
    again = CliRunner().invoke(main, ["rig", "new", str(out)])
    assert again.exit_code == 2 and "exists" in again.output
    assert out.read_text() == text
    forced = CliRunner().invoke(main, ["rig", "new", "--from", "bench", "--force", str(out)])
    assert forced.exit_code == 0 and "bench rig" in forced.output

"""Campaign files, the runner (parallel, resume after a kill, failures), and the report."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from hil.campaign.spec import load_campaign
from hil.campaign.runner import CampaignInterrupted, run_campaign
from hil.cli.main import main
from hil.record.mcap_read import read_run
from hil.campaign.report import write_report
from hil.config.validation import ConfigError
from tests.conftest import HIL, hil_argv, PROFILES, ROOT

CAMPAIGNS = PROFILES / "campaigns"


def write_campaign(tmp_path, body: str, name: str = "c") -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(f'name = "{name}"\n' + body)
    return p


SMALL = """rig = "simulated"
duration_s = {duration}
settle_s = 0.5
reference = "table-3.2"
[[group]]
axes = ["az"]
controllers = ["standard", "lte"]
profiles = ["yaw-1hz", "yaw-5hz"]
[[group]]
axes = ["el"]
controllers = ["standard"]
profiles = ["pitch-1hz"]
"""


def test_shipped_campaigns_check():
    sim = load_campaign(CAMPAIGNS / "thesis-simulation.toml")
    assert len(sim.runs) == 40 and {r.duration_s for r in sim.runs} == {20.0}
    assert {(r.axis, r.profile.split("-")[0]) for r in sim.runs} == {("az", "yaw"), ("el", "pitch")}
    exp = load_campaign(CAMPAIGNS / "thesis-experiment.toml")
    assert len(exp.runs) == 40 and exp.rig.spec.kind == "bench"
    assert {r.duration_s for r in exp.runs} == {30.0}
    assert "yaw-1hz" in exp.envelope  # 187 deg/s^2 against Table 4.1's 140: reported, allowed
    assert len(load_campaign(CAMPAIGNS / "smoke.toml").runs) == 8


@pytest.mark.parametrize(
    "body, field, words",
    [
        (
            '[[group]]\naxes = ["az"]\ncontrollers = ["standard", "pid"]\nprofiles = ["yaw-1hz"]\n',
            "group.0.controllers.1",
            "standard",
        ),
        (
            'duration_s = -3\n[[group]]\naxes = ["az"]\ncontrollers = ["standard"]\nprofiles = ["yaw-1hz"]\n',
            "duration_s",
            "> 0",
        ),
        (
            '[[group]]\naxes = ["az"]\ncontrollers = ["standard"]\nprofiles = ["yaw-1hz", "nope"]\n',
            "group.0.profiles.1",
            "no profile named 'nope'",
        ),
        (
            'rig = "bench"\n[[group]]\naxes = ["az"]\ncontrollers = ["standard"]\nprofiles = ["yaw-1hz"]\n',
            "group.0.profiles.0",
            "platform.yaw.acceleration",
        ),
        (
            'settle_s = 30\n[[group]]\naxes = ["az"]\ncontrollers = ["standard"]\nprofiles = ["yaw-1hz"]\n',
            "settle_s",
            "below duration_s",
        ),
    ],
)
def test_bad_campaigns_fail_naming_file_and_field(tmp_path, body, field, words):
    path = write_campaign(tmp_path, body)
    with pytest.raises(ConfigError) as exc:
        load_campaign(path)
    msg = str(exc.value)
    assert str(path) in msg and field in msg and words in msg
    res = CliRunner().invoke(main, ["campaign", str(path), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and field in res.output
    assert not (tmp_path / "o").exists()  # nothing ran


def test_check_dry_runs_a_campaign(tmp_path):
    res = CliRunner().invoke(main, ["check", str(CAMPAIGNS / "thesis-experiment.toml")])
    assert res.exit_code == 0, res.output
    assert "40 runs" in res.output and "exceeds the platform envelope" in res.output


@pytest.fixture(scope="module")
def small_campaign(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("camp")
    path = write_campaign(tmp, SMALL.format(duration=2.0))
    out = tmp / "out"
    res = CliRunner().invoke(
        main, ["campaign", str(path), "--out", str(out), "--jobs", "2", "--json"]
    )
    assert res.exit_code == 0, res.output
    return path, out, json.loads(res.stdout)


def test_run_ids_keep_the_profile_name():
    runs = load_campaign(CAMPAIGNS / "thesis-simulation.toml").runs
    assert runs[0].run_id == "az-standard-yaw-0.5hz-seed1" and runs[0].profile_name == "yaw-0.5hz"
    assert len({r.run_id for r in runs}) == 40


def test_campaign_runs_in_parallel_and_records_every_run(small_campaign):
    _path, out, printed = small_campaign
    doc = json.loads((out / "results.json").read_text())
    runs = doc["runs"]
    assert [r["run_id"] for r in runs] == [
        "az-standard-yaw-1hz-seed1",
        "az-standard-yaw-5hz-seed1",
        "az-lte-yaw-1hz-seed1",
        "az-lte-yaw-5hz-seed1",
        "el-standard-pitch-1hz-seed1",
    ]
    for r in runs:
        for key in (
            "axis",
            "controller",
            "frequency_hz",
            "amplitude_pp_deg",
            "stabilization_std_urad",
            "status",
        ):
            assert r[key] is not None, key
        assert r["status"] == "ok" and r["stabilization_std_urad"] > 0
        topics, meta = read_run(out / r["mcap"])  # each run's log reads back
        assert len(topics["/hil/tick"]) == 2000
    assert runs[0]["thesis_urad"] == 31.0 and runs[0]["amplitude_pp_deg"] == 9.5
    csv_lines = (out / "results.csv").read_text().splitlines()
    assert len(csv_lines) == 6 and csv_lines[0].startswith("run_id,axis,controller")
    assert printed["summary"]["ok"] == 5 and (out / "report.md").exists()


def test_the_same_campaign_gives_the_same_numbers(small_campaign, tmp_path):
    path, out, _ = small_campaign
    checked = load_campaign(path)
    rows = run_campaign(checked, tmp_path / "again", jobs=1)  # sequential, in this process
    first = {
        r["run_id"]: r["stabilization_std_urad"]
        for r in json.loads((out / "results.json").read_text())["runs"]
    }
    assert {r["run_id"]: r["stabilization_std_urad"] for r in rows} == first  # bit for bit


def test_existing_results_need_resume(small_campaign):
    path, out, _ = small_campaign
    res = CliRunner().invoke(main, ["campaign", str(path), "--out", str(out)])
    assert res.exit_code == 2 and "--resume" in res.output


def test_killed_campaign_resumes_without_redoing_finished_runs(tmp_path):
    body = SMALL.format(duration=8.0)
    path = write_campaign(tmp_path, body)
    out = tmp_path / "out"
    cmd = HIL + hil_argv("campaign", path, "--out", out, "--jobs 1 --no-report")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    results = out / "results.json"
    deadline = time.monotonic() + 120
    done = []
    while time.monotonic() < deadline and proc.poll() is None:
        if results.exists():
            done = [r for r in json.loads(results.read_text())["runs"] if r["status"] == "ok"]
            if len(done) >= 2:
                break
        time.sleep(0.02)
    assert proc.poll() is None, "the campaign finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {r["run_id"]: r for r in json.loads(results.read_text())["runs"]}
    assert 2 <= len(before) < 5
    res = subprocess.run(
        cmd + ["--resume", "--json"], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 0, res.stderr
    after = {r["run_id"]: r for r in json.loads(results.read_text())["runs"]}
    assert len(after) == 5 and all(r["status"] == "ok" for r in after.values())
    for run_id, row in before.items():  # finished runs were not redone: same row, same timing
        assert after[run_id]["wall_s"] == row["wall_s"]
    assert f"resume: {len(before)} of 5 runs already done" in res.stderr


def test_a_failed_run_is_recorded_and_the_campaign_goes_on(tmp_path, monkeypatch):
    import hil.loop.run

    real = hil.loop.run.run_test

    def flaky(req):
        if req.profile.name == "yaw-5hz":
            raise RuntimeError("driver fell over")
        return real(req)

    monkeypatch.setattr(hil.loop.run, "run_test", flaky)
    checked = load_campaign(write_campaign(tmp_path, SMALL.format(duration=1.0)))
    rows = run_campaign(checked, tmp_path / "out", jobs=1)
    status = {r["run_id"]: (r["status"], r["reason"]) for r in rows}
    assert status["az-standard-yaw-5hz-seed1"] == ("failed", "RuntimeError: driver fell over")
    assert sum(s == "ok" for s, _ in status.values()) == 3
    md = write_report(tmp_path / "out").read_text()
    assert "driver fell over" in md


def test_bench_campaign_asks_before_arming_and_stops_when_declined(tmp_path):
    body = (
        'rig = "bench"\nallow_envelope = true\n[[group]]\naxes = ["az"]\n'
        'controllers = ["standard"]\nprofiles = ["yaw-1hz", "yaw-2hz"]\n'
    )
    checked = load_campaign(write_campaign(tmp_path, body))
    asked = []

    def decline(run):
        asked.append(run.run_id)
        return False

    with pytest.raises(CampaignInterrupted):
        run_campaign(checked, tmp_path / "o1", jobs=4, confirm=decline)
    assert asked == ["az-standard-yaw-1hz-seed1"]  # one at a time, asked before the first
    rows = run_campaign(checked, tmp_path / "o2", confirm=lambda run: True)
    # no NI-DAQmx driver is installed here: each run fails with that reason (after the safe
    # path), the campaign goes on
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert all("NI-DAQmx" in r["reason"] for r in rows)


def test_report_has_the_thesis_table_traces_and_bars(small_campaign):
    _path, out, _ = small_campaign
    md = write_report(out, "md").read_text()
    assert "| controller | 1 Hz | 5 Hz |" in md
    assert "(31, x" in md and "(60, x" in md  # Table 3.2's standard azimuth values beside ours
    assert "lowest error" in md.lower()
    for name in ("bars-az.png", "bars-el.png", "traces-az-standard.png", "traces-az-lte.png"):
        assert (out / "report" / name).stat().st_size > 5000
    html = write_report(out, "html").read_text()
    assert html.count("data:image/png;base64,") == 5 and "<table>" in html
    res = CliRunner().invoke(main, ["report", str(out), "--format", "html"])
    assert res.exit_code == 0 and "report.html" in res.output


def test_each_row_keeps_the_report_trace_its_log_holds(small_campaign):
    # the report draws the rows' traces, not the logs: they must be the log's samples (every
    # 2nd tick of the 5 s after settling; 4 significant digits: 1e-3 relative)
    import numpy as np

    from hil.campaign.report import load_rows
    from hil.record.mcap_read import read_run

    _path, out, _ = small_campaign
    _camp, rows = load_rows(out)
    r = next(r for r in rows if r["status"] == "ok")
    trace = r["error_trace"]
    ticks = read_run(out / r["mcap"])[0]["/hil/tick"]
    t = ticks["t"] - ticks["t"][0]
    sel = (t >= r["settle_s"] - 1e-9) & (t < r["settle_s"] + 5.0 - 1e-9)
    e = ticks[f"{r['axis']}_stabilization_error"][sel][(np.flatnonzero(sel) % 2) == 0] * 1e6
    assert len(trace["error_urad"]) == len(e) > 100
    np.testing.assert_allclose(trace["t_s"], t[sel][(np.flatnonzero(sel) % 2) == 0], atol=1e-6)
    np.testing.assert_allclose(trace["error_urad"], e, rtol=1e-3, atol=1e-9)


def test_ctrl_c_on_a_sequential_campaign_records_the_run_as_aborted_and_stops(
    tmp_path, monkeypatch
):
    import hil.loop.run

    real = hil.loop.run.run_test
    calls = []

    from hil.rig import stop as hil_stop
    from hil.loop.scheduler import LoopFault

    def interrupted(req):
        calls.append(req.profile.name)
        if req.profile.name == "yaw-5hz":  # SIGINT / SIGTERM set the flag; the loop stops
            hil_stop.request(signal.SIGINT)
            raise LoopFault("stopped by the operator (SIGINT)", 120)
        return real(req)

    monkeypatch.setattr(hil.loop.run, "run_test", interrupted)
    checked = load_campaign(write_campaign(tmp_path, SMALL.format(duration=1.0)))
    try:
        with pytest.raises(CampaignInterrupted):
            run_campaign(checked, tmp_path / "out", jobs=1)
    finally:
        hil_stop.clear()
    rows = json.loads((tmp_path / "out" / "results.json").read_text())["runs"]
    assert [(r["profile"], r["status"]) for r in rows] == [
        ("yaw-1hz", "ok"),
        ("yaw-5hz", "aborted"),
    ]
    assert calls == ["yaw-1hz", "yaw-5hz"]  # nothing ran after the interrupt


def _copy_folder(out, tmp_path):
    import shutil

    dst = tmp_path / "copy"
    shutil.copytree(out, dst)
    return dst


def test_resume_refuses_another_campaigns_folder_and_deletes_nothing(small_campaign, tmp_path):
    _path, out, _ = small_campaign
    folder = _copy_folder(out, tmp_path)
    before = (folder / "results.json").read_text()
    other = write_campaign(tmp_path, SMALL.format(duration=1.0), name="other")
    res = CliRunner().invoke(main, ["campaign", str(other), "--out", str(folder), "--resume"])
    assert res.exit_code == 2 and "holds the results of campaign 'c'" in res.output, res.output
    assert (folder / "results.json").read_text() == before
    # the same name from an edited file (another digest) is refused as well
    edited = tmp_path / "edited"
    edited.mkdir()
    same_name = write_campaign(edited, SMALL.format(duration=3.0))
    res = CliRunner().invoke(main, ["campaign", str(same_name), "--out", str(folder), "--resume"])
    assert res.exit_code == 2 and "different file" in res.output, res.output
    assert (folder / "results.json").read_text() == before


@pytest.mark.parametrize("damage", ["truncate", "garbage", "not-a-list", "bad-row", "nan"])
def test_a_damaged_results_file_fails_resume_and_report_with_one_line(
    small_campaign, tmp_path, damage
):
    path, out, _ = small_campaign
    folder = _copy_folder(out, tmp_path)
    results = folder / "results.json"
    text = results.read_text()
    doc = json.loads(text)
    if damage == "truncate":
        results.write_text(text[: len(text) // 2])
    elif damage == "garbage":
        results.write_bytes(b"\xff\xfe\x00garbage")
    elif damage == "not-a-list":
        doc["runs"] = {"a": 1}
        results.write_text(json.dumps(doc))
    elif damage == "bad-row":
        doc["runs"][0] = {"run_id": 3}
        results.write_text(json.dumps(doc))
    else:
        doc["runs"][0]["stabilization_std_urad"] = "lots"
        results.write_text(json.dumps(doc))
    for args in (
        ["campaign", str(path), "--out", str(folder), "--resume"],
        ["report", str(folder)],
        ["report", str(folder), "--format", "html"],
    ):
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 2, (args, res.output)
        assert "results.json" in res.output and "Traceback" not in res.output
        assert len(res.output.strip().splitlines()) == 1, res.output


def test_the_html_report_runs_no_script_from_a_campaign_file(small_campaign, tmp_path):
    _path, out, _ = small_campaign
    folder = _copy_folder(out, tmp_path)
    doc = json.loads((folder / "results.json").read_text())
    evil = "<script>alert(1)</script><img src=x onerror=alert(2)>"
    doc["campaign"]["name"] = f"x{evil}"
    doc["campaign"]["rig"] = evil
    doc["runs"][0] |= {"status": "failed", "reason": evil, "run_id": f"r{evil}"}
    doc["runs"][1]["profile"] = f"p|{evil}"
    (folder / "results.json").write_text(json.dumps(doc))
    html = write_report(folder, "html").read_text()
    assert "<script" not in html and "<img src=x" not in html  # shown as text, never run
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html and "&lt;img src=x" in html
    md = write_report(folder, "md").read_text()
    assert "<script>" not in md


FIGURE_WORKERS_SCRIPT = """
import sys, time
from hil.rig import stop
stop.install()
stop.interruptible()  # as `hil report` runs
from hil.campaign import report

def slow(seconds):
    time.sleep(seconds)
    return b"png"

print("ready", flush=True)
try:
    report._rendered([("a", "a", (slow, (120,))), ("b", "b", (slow, (120,)))])
except KeyboardInterrupt:
    sys.exit(130)
except stop.StopRequested:
    sys.exit(130)
"""


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(x) for x in out.split()]


def _gone(pids, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        alive = [p for p in pids if os.path.exists(f"/proc/{p}") and _not_zombie(p)]
        if not alive:
            return True
        time.sleep(0.05)
    return False


def _not_zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as fh:
            return "zombie" not in fh.read().lower()
    except OSError:
        return False


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_the_report_figure_workers_stop_with_the_report(sig):
    """The report draws its figures on two forked workers: a stop of the report (SIGINT,
    SIGTERM: exit 130 within 2 s) or its death (SIGKILL) ends them too, within 2 s, however
    long the figure in progress would take (here 120 s)."""
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-c", FIGURE_WORKERS_SCRIPT], cwd=ROOT, stdout=subprocess.PIPE
    )
    try:
        assert proc.stdout.readline().strip() == b"ready"
        end = time.monotonic() + 30
        while len(workers := _children(proc.pid)) < 2 and time.monotonic() < end:
            time.sleep(0.05)
        assert len(workers) == 2, workers
        time.sleep(0.5)  # both are inside their figure now
        t0 = time.monotonic()
        proc.send_signal(sig)
        code = proc.wait(timeout=30)
        if sig != signal.SIGKILL:
            assert code == 130 and time.monotonic() - t0 < 2.0, (code, time.monotonic() - t0)
        assert _gone(workers, 2.0), [p for p in workers if _not_zombie(p)]
    finally:
        proc.kill()
        proc.wait()

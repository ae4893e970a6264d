"""Storage and processes: a log path that cannot be written is refused before arming; a disk
that fills mid-run stops the run safely and names the file that holds the data; killed or
group-signalled runs and campaigns leave no worker, no shared-memory ring and no unfinished
log behind."""

import contextlib
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from hil.cli.main import main
from hil.record.mcap_read import read_run
from hil.record.recorder import SHM_PREFIX, remove_stale_rings
from hil.rig.interface import Status
from tests.conftest import HIL, ROOT, hil_argv, invoke_hil, start_realtime_run, wall_clock_rig


@contextlib.contextmanager
def small_disk(folder: Path, size: str):
    """A real file system of ``size`` (tmpfs) at ``folder``, as a full disk is met on a rig PC;
    the test is skipped where it cannot be mounted (needs root)."""
    folder.mkdir()
    if subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], capture_output=True
    ).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


@pytest.fixture
def tiny_disk(tmp_path):
    """A real 1 MB file system."""
    with small_disk(tmp_path / "mnt", "1m") as mnt:
        yield mnt


def _run(args, **kw):
    return subprocess.run(HIL + args, cwd=ROOT, capture_output=True, text=True, timeout=300, **kw)


@pytest.mark.parametrize("clock", [[], ["--realtime", "--no-fifo"]])
def test_a_disk_that_fills_mid_run_stops_safely_and_names_the_partial(tiny_disk, clock):
    log = tiny_disk / "run.mcap"  # a 20 s run logs ~5 MB: the disk fills after ~3 s
    rig = wall_clock_rig(tiny_disk.parent)  # a stall trip is not the failure guarded against
    argv = hil_argv("run --rig", rig, "--axis az --profile yaw-1hz --duration 20 --json --log", log)
    res = _run(argv + clock)
    assert res.returncode == 3, res.stderr
    # with --json the error is one JSON object on stdout, with the run's figures so far, and
    # stderr stays empty (README: errors in one place)
    assert res.stderr == "" and len(res.stdout.strip().splitlines()) == 1, res.stderr
    doc = json.loads(res.stdout)
    partial = tiny_disk / "run.mcap.partial"
    assert not log.exists() and partial.exists()
    assert str(partial) in doc["error"] and "log finished" not in doc["error"]
    assert doc["exit_code"] == 3
    if not clock:  # the run's figures are still printed
        assert doc["fault"]
    out = Path(str(tiny_disk.parent / "salvaged.mcap"))
    sal = CliRunner().invoke(main, ["salvage", str(partial), "--out", str(out), "--json"])
    assert sal.exit_code == 0, sal.output
    assert json.loads(sal.output)["ticks"] > 1000  # the ticks written before are kept
    assert len(read_run(out)[0]["/hil/tick"]) == json.loads(sal.output)["ticks"]


def test_a_file_size_limit_stops_safely_too(tmp_path):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (400_000, 400_000))  # ulimit -f

    log = tmp_path / "run.mcap"
    res = subprocess.run(
        HIL
        + ["run", "--axis", "az", "--profile", "yaw-1hz", "--duration", "10", "--log", str(log)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=limit,
    )
    assert res.returncode == 3, res.stderr
    assert "Traceback" not in res.stderr and "run.mcap.partial" in res.stderr


def test_an_unwritable_or_uncreatable_log_folder_is_refused_before_arming(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    mounted = not subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)], capture_output=True
    ).returncode
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    cases = [
        (blocker / "run.mcap", "cannot create the folder"),
        (tmp_path, "is a directory"),
        (tmp_path / ("n" * 300 + ".mcap"), "file name of 305 characters"),
    ]
    if mounted:
        cases.append((ro / "run.mcap", "cannot write"))
    try:
        for log, words in cases:
            res = invoke_hil("run --axis az --profile yaw-1hz --duration 2 --log", log)
            assert res.exit_code == 2, (log, res.output)
            assert words in res.output and "Traceback" not in res.output
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(ro)], capture_output=True)


def _children(pid: int) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                stat = (p / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(p.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


CAMPAIGN = """name = "long"
duration_s = 60.0
settle_s = 1.0
seeds = [1, 2]
[[group]]
axes = ["az"]
controllers = ["standard", "sdf-lqr"]
profiles = ["yaw-1hz", "yaw-2hz"]
"""


def _start_campaign(tmp_path, **kw):
    camp = tmp_path / "long.toml"
    camp.write_text(CAMPAIGN)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        HIL + ["campaign", str(camp), "--out", str(out), "--jobs", "2", "--no-report"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # both workers are in a run: their logs are open
        if len(list((out / "mcap").glob("*.partial"))) >= 2:
            return proc, out
        time.sleep(0.05)
    proc.kill()
    raise AssertionError(f"the campaign did not start: {proc.stderr.read()}")


def test_a_killed_campaign_leaves_no_worker_behind(tmp_path):
    proc, out = _start_campaign(tmp_path)
    workers = _children(proc.pid)  # the pool's workers (and multiprocessing's tracker)
    assert len(workers) >= 2
    proc.kill()  # SIGKILL: no chance to clean up in the runner itself
    proc.wait()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers), "a worker outlived its campaign"
    assert not list((out / "mcap").glob("*.partial"))  # the runs in flight finished their logs


def test_a_process_group_sigterm_stops_a_campaign_cleanly(tmp_path):
    proc, out = _start_campaign(tmp_path, start_new_session=True)
    os.killpg(proc.pid, signal.SIGTERM)  # what systemd sends to a service
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == 3, err
    assert "Traceback" not in err and "Error" not in err, err
    assert "campaign stopped" in err
    rows = json.loads((out / "results.json").read_text())["runs"]
    assert rows and all(r["status"] == "aborted" for r in rows)
    assert not list((out / "mcap").glob("*.partial"))
    logged = [r for r in rows if r["mcap"]]  # the runs in flight (the others never started)
    assert len(logged) >= 2
    for r in logged:  # their logs are finished, the last row the safe state
        topics = read_run(out / r["mcap"])[0]
        if "/hil/tick" in topics:  # (none when it stopped during the zeroing at rest)
            assert topics["/hil/tick"]["status"][-1] & int(Status.SAFE_STATE)
    assert all("nothing was armed" in r["reason"] for r in rows if not r["mcap"])


def _rings(pid: int) -> list[str]:
    return [n for n in os.listdir("/dev/shm") if n.startswith(f"{SHM_PREFIX}{pid}-")]


def test_a_killed_realtime_run_leaves_no_shared_memory(tmp_path):
    log = tmp_path / "k.mcap"
    proc = start_realtime_run(log, 1, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert _rings(proc.pid)
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (_rings(proc.pid) or not log.exists()):
        time.sleep(0.1)
    assert not _rings(proc.pid)  # the recorder unlinked it after finishing the log
    assert log.exists()


def test_a_ring_left_by_runs_killed_together_is_removed_at_the_next_start(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # a pid that is gone
    name = f"{SHM_PREFIX}{dead.pid}-1-abcdef"
    Path("/dev/shm", name).write_bytes(b"\0" * 4096)
    mine = f"{SHM_PREFIX}{os.getpid()}-99-abcdef"
    Path("/dev/shm", mine).write_bytes(b"\0" * 16)
    try:
        removed = remove_stale_rings()
        assert name in removed and not Path("/dev/shm", name).exists()
        assert Path("/dev/shm", mine).exists()  # a live run's ring is kept
    finally:
        for n in (name, mine):
            Path("/dev/shm", n).unlink(missing_ok=True)


def test_a_sweep_into_a_full_disk_is_one_line_and_leaves_no_temporary_file(tmp_path):
    """A sweep's results fill a 200 kB file system after ~50 rows: exit 2 naming the file,
    one line, no "Exception ignored in ParquetWriter.__del__" traceback, no results.json.tmp."""
    with small_disk(tmp_path / "small", "200k") as mnt:
        camp = tmp_path / "full.toml"
        camp.write_text(
            'name = "full"\nrig = "simulated"\nduration_s = 1.0\nsettle_s = 0.2\n'
            'log = "summary"\n[[group]]\naxes = ["az"]\ncontrollers = ["standard"]\n'
            'profiles = ["yaw-1hz"]\n[sweep]\nsamples = 400\n[[sweep.parameter]]\n'
            'path = "axes.az.coulomb_friction_nm"\ndistribution = "scale"\nlow = 0.9\n'
            "high = 1.1\n"
        )
        res = _run(["campaign", str(camp), "--out", str(mnt / "out"), "--jobs", "2"])
        assert res.returncode == 2, res.stderr[-2000:]
        last = res.stderr.strip().splitlines()[-1]
        assert "No space left on device" in last and str(mnt / "out") in last, last
        assert "Traceback" not in res.stderr and "Exception ignored" not in res.stderr
        assert not list((mnt / "out").glob("*.tmp")), list((mnt / "out").iterdir())

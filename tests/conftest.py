import sys
import subprocess
import time
from pathlib import Path

import pytest

from hil.config.rigfile import load_rig

ROOT = Path(__file__).resolve().parent.parent
PROFILES = ROOT / "profiles"

WALL_CLOCK_SAFETY = "\n[safety]\nmax_stall_ms = 250\n"
"""A ``[safety]`` table for wall-clock tests that are not about the stall limit (events,
telemetry, storage, salvage): the default 20 ms trips on this shared 2-core VM's own host stalls
(23 and 44.6 ms seen in CI), which is not what those tests guard against; 250 ms still stops a
loop that is really blocked (the failures they guard against block for seconds). A test adds
its own ``[safety]`` keys after this text."""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wall_clock_rig_text(*tables: str) -> str:
    """simulated.toml's text with :data:`WALL_CLOCK_SAFETY`; ``tables``: more keys of the
    ``[safety]`` table first (lines without a header), then other tables."""
    return (PROFILES / "rigs" / "simulated.toml").read_text() + WALL_CLOCK_SAFETY + "".join(tables)


def wall_clock_rig(folder: Path, *tables: str, name: str = "wall-clock.toml") -> Path:
    """A rig file of :func:`wall_clock_rig_text` in ``folder``."""
    path = folder / name
    path.write_text(wall_clock_rig_text(*tables))
    return path


_SESSION: dict[str, str] = {}
"""The session's own folder (``root``): pytest's tmp_path folders, the default runs folder, the
kernels' marker and every process's temp folder (TMPDIR) live under it."""


def pytest_sessionfinish(session, exitstatus):
    """A passing session's files go with it: tmp_path folders (module fixtures' ones included,
    which pytest's retention policy keeps: 391 MB of them), and what processes it started left in
    their temp folder (Dask's scratch space, a kill -9'd campaign's files); a failing session's
    stay, named."""
    import shutil

    root = _SESSION.get("root")
    if root is None:
        return
    if exitstatus == 0:
        shutil.rmtree(root, ignore_errors=True)
    else:
        print(f"\nthe failed session's files: {root}")


def pytest_configure(config):
    """Default outputs (logs of runs without --log, campaign folders, plots) go to a folder of
    the session's, not the checkout's runs/; subprocesses inherit it. The numba kernels are
    compiled (or loaded) once here."""
    import os
    import tempfile

    root = Path(tempfile.mkdtemp(prefix="hil-test-"))
    _SESSION["root"] = str(root)
    for name in ("tmp", "basetemp", "cache", "runs"):
        (root / name).mkdir()
    if config.option.basetemp is None:
        config.option.basetemp = str(root / "basetemp")
    if "HIL_RUNS" not in os.environ:
        os.environ["HIL_RUNS"] = str(root / "runs")
    # every process of the session (this one included) makes its temp files in the session's
    os.environ["TMPDIR"] = str(root / "tmp")
    tempfile.tempdir = None
    # the kernels' "compiled here" marker in a folder of the session's (not the user's cache),
    # written now: commands under test then print no first-run announcement
    # (tests/test_cli_startup.py checks the announcement with a folder of its own)
    os.environ["XDG_CACHE_HOME"] = str(root / "cache")
    from hil.loop.kernels import compile_kernels

    compile_kernels()


@pytest.fixture(scope="session")
def sim_rig():
    return load_rig(PROFILES / "rigs" / "simulated.toml")


class RowKeeper:
    """A record-stream consumer that keeps every row (for tests)."""

    def __init__(self) -> None:
        self.blocks: list = []

    def consume(self, block) -> None:
        self.blocks.append(block.copy())

    def close(self) -> None:
        pass

    def array(self):
        import numpy as np

        return np.concatenate(self.blocks) if self.blocks else np.zeros((0, 0))


@pytest.fixture
def closed_loop(sim_rig):
    """The fused loop on the software plant, built directly (no CLI, no files): what
    ``hil run`` assembles, as a function (controller, profile, duration_s, seed, axis,
    settle_s, spec) -> (record rows, the figure of merit's summary). Like bluesky's ``RE``
    fixture: tests of controllers and of the scheduler call this, not the command line."""
    from drivers.simulated import SimulatedRig
    from hil.profiles.loader import find_profile
    from hil.estimation.sensing import OffsetZeroing
    from hil.loop.fused_loop import FusedLoop
    from hil.loop.safety import SafetyMonitor
    from hil.loop.scheduler import Scheduler
    from hil.record.layout import RecordStream
    from hil.record.metrics import StabilizationMetric

    def run(
        controller="standard",
        profile="yaw-1hz",
        duration_s=10.0,
        seed=1,
        axis="az",
        settle_s=1.0,
        spec=None,
    ):
        spec = spec or sim_rig.spec
        rate = spec.loop.rate_hz
        zero = int(round(spec.zeroing.duration_s * rate))
        start_s = zero / rate
        rig = SimulatedRig(
            spec, find_profile(profile).base_arrays().delayed(start_s), seed, None, start_s
        )
        metric, rows = StabilizationMetric(axis, settle_s), RowKeeper()
        stream = RecordStream([metric, rows])
        sched = Scheduler(
            rig,
            FusedLoop(spec, controller),
            stream,
            int(round(duration_s * rate)),
            SafetyMonitor(spec),
            OffsetZeroing(spec, zero) if zero else None,
        )
        try:
            sched.run()
        finally:
            stream.close()
            rig.close()
        return rows.array(), metric.summary()

    return run


HIL = [sys.executable, "-m", "hil.cli"]
"""The ``hil`` command in a child process (as the console script runs it)."""


def hil_argv(*parts) -> list[str]:
    """A command line for ``hil``: strings split on spaces, anything else (paths, numbers) one
    argument each, so a test reads ``hil_argv("run --axis az --log", log)``."""
    out: list[str] = []
    for p in parts:
        out += p.split() if isinstance(p, str) else [str(p)]
    return out


PIPES = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True}
"""A child's output captured as text (for :func:`hil_process`)."""


def hil_process(*parts, **popen) -> subprocess.Popen:
    """``hil`` started in a child process from the checkout: ``parts`` as for :func:`hil_argv`,
    ``popen`` as for :class:`subprocess.Popen`."""
    return subprocess.Popen(HIL + hil_argv(*parts), cwd=ROOT, **popen)


def start_realtime_run(log: Path, min_log_bytes: int, timeout_s: float = 60.0, **popen):
    """``hil run --axis az --profile yaw-1hz --duration 30 --realtime --no-fifo --log LOG`` (on
    :func:`wall_clock_rig`) in a
    child process, returned once ``LOG.partial`` holds ``min_log_bytes`` (the run is logging;
    start-up, with imports, the recorder process and the 1 s zeroing, takes 3-10 s on a loaded
    2-core VM). ``popen``: as for :class:`subprocess.Popen` (cwd is the checkout)."""
    rig = wall_clock_rig(log.parent, name=log.stem + "-rig.toml")
    proc = hil_process(
        "run --rig",
        rig,
        "--axis az --profile yaw-1hz --duration 30 --realtime --no-fifo --log",
        log,
        **popen,
    )
    partial = log.with_name(log.name + ".partial")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and (
        not partial.exists() or partial.stat().st_size < min_log_bytes
    ):
        time.sleep(0.01)
    return proc


def invoke_hil(*parts):
    """``hil`` in this process (click's runner): ``invoke_hil("run --axis az --log", log)``."""
    from click.testing import CliRunner

    from hil.cli.main import main

    return CliRunner().invoke(main, hil_argv(*parts))


def child_pids(pid: int, at_least: int = 1, timeout_s: float = 120.0) -> list[str]:
    """The child processes of ``pid`` once there are ``at_least`` of them (or the timeout)."""
    import subprocess
    import time

    end, kids = time.monotonic() + timeout_s, []
    while time.monotonic() < end and len(kids) < at_least:
        kids = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
        kids = kids.split()
        time.sleep(0.1)
    return kids


def alive(pid: str) -> bool:
    """Whether ``pid`` still runs (a zombie waiting to be reaped has ended)."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            return "zombie" not in fh.read().lower()
    except OSError:
        return False


def still_running(pids: list[str], within_s: float = 2.5) -> list[str]:
    """The ``pids`` still running after up to ``within_s`` seconds of waiting for them."""
    import time

    end = time.monotonic() + within_s
    while time.monotonic() < end and any(alive(p) for p in pids):
        time.sleep(0.05)
    return [p for p in pids if alive(p)]

"""The compiled (numba) kernels of the plant, sensing, filters and safety check: compiled once,
announced, before the first run that needs them, instead of silently inside its first tick.

numba caches each kernel next to its module (``cache=True``); a cold cache costs 24-42 s of
compilation on a 2-core machine (measured: the two halves side by side, or one after the
other). :func:`kernels_ready` says whether this package's kernels, as they are now, were
compiled here before (a marker keyed by the kernel modules' source, the numba and Python
versions, under the user's cache folder); :func:`compile_kernels` compiles
them all by short software-plant runs in virtual time (the 1 kHz and the 5 kHz estimator
paths, in compiled blocks and tick by tick, no log) and writes the marker.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from pathlib import Path

KERNEL_MODULES = (
    "hil/plant/dynamics.py",
    "hil/estimation/sensing.py",
    "hil/estimation/kalman.py",
    "hil/loop/safety.py",
    "hil/control/kernels.py",
    "hil/loop/batch.py",
    "hil/units.py",
)
ANNOUNCEMENT = "compiling kernels, first run only, ~30 s ..."


def _marker() -> Path:
    import numba

    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256(f"{numba.__version__} {sys.version}".encode())
    for rel in KERNEL_MODULES:
        h.update((root / rel).read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "hil"
    return base / f"kernels-{h.hexdigest()[:16]}.ok"


def kernels_ready() -> bool:
    try:
        return _marker().is_file()
    except OSError:
        return False


def compile_kernels() -> float:
    """Compile (or load) every kernel a simulated run uses; seconds it took."""
    from hil.config.paths import profiles_dir
    from hil.profiles.loader import find_profile
    from hil.config.rigfile import load_rig
    from hil.loop.run import RunRequest, run_test

    t0 = time.perf_counter()
    for rig in ("simulated.toml", "simulated-5khz.toml"):
        for batch in (True, False):  # the virtual-time blocks, and the wall clock's tick path
            req = RunRequest(
                rig=load_rig(profiles_dir() / "rigs" / rig),
                profile=find_profile("yaw-1hz"),
                axis="az",
                duration_s=0.01,
                settle_s=0.0,
                log_mode="none",
                batch=batch,
            )
            run_test(req)
    seconds = time.perf_counter() - t0
    try:
        marker = _marker()
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text(f"compiled in {seconds:.1f} s\n")
    except OSError:
        pass  # no writable cache folder: announced again next time, compiled by numba's cache
    return seconds


def compile_part(part: str) -> None:
    """Compile one of the two independent halves of the kernels, for :func:`compile_in_child`
    to run side by side on two cores (the blocks, which call both, come after): ``plant`` (the
    plant's tick and the sensors' reads, ~13 s here) or ``loop`` (sensing, filters, the compiled
    controllers, the safety checks)."""
    from hil.config.paths import profiles_dir
    from hil.config.rigfile import load_rig
    from hil.profiles.loader import find_profile

    rigs = [
        load_rig(profiles_dir() / "rigs" / r) for r in ("simulated.toml", "simulated-5khz.toml")
    ]
    if part == "plant":
        from hil.rig.factory import build_rig

        for loaded in rigs:
            rig = build_rig(loaded, find_profile("yaw-1hz").base_arrays(), 1, None, 0.0)
            rig.arm()
            rig.tick_source.wait()
            rig.tick_source.wait()
            rig.close()
        return
    import numpy as np

    from hil.loop.fused_loop import FusedLoop
    from hil.loop.safety import SafetyMonitor, check_kernel
    from hil.record import layout as R
    from hil.rig.interface import RawSample

    for loaded in rigs:
        for compiled in (True, False):
            loop = FusedLoop(loaded.spec, "standard")
            if compiled:
                loop.use_compiled()
            sample, row = RawSample(loop.per_tick), np.zeros(R.N_FIELDS)
            loop.step(sample, row)
            safety = SafetyMonitor(loaded.spec)
            safety.check(sample, row)
            lim, st, window, lay = safety.kernel_arrays()
            check_kernel(lim, st, window, lay, 0, row, sample.accel_v, sample.gyro_dps, 0.0,
                         safety.abort)  # fmt: skip


def ensure_compiled(say) -> None:
    """Compile the kernels first if they were not compiled here yet, saying so with ``say``
    (one line before, one after). The compile runs in a child process (numba holds the
    interpreter for seconds at a time, so a stop flag read here would wait for it): an operator
    stop kills the child within ~0.1 s and raises :class:`hil.rig.stop.StopRequested` (exit 130:
    nothing was armed); the next run compiles again (numba's cache files are replaced whole)."""
    if kernels_ready():
        return
    say(ANNOUNCEMENT)
    seconds = compile_in_child()
    say(f"kernels ready ({seconds:.0f} s; cached for the next runs)")


def compile_in_child(poll_s: float = 0.05) -> float:
    """:func:`compile_kernels` in child processes that die with this one: the two halves of
    :func:`compile_part` side by side, then the rest (the blocks); seconds it took."""
    t0 = time.perf_counter()
    _children(["compile_part('plant')", "compile_part('loop')"], poll_s)
    _children(["compile_kernels()"], poll_s)
    return time.perf_counter() - t0


def _children(calls: list[str], poll_s: float) -> None:
    """Run each call of this module in a child of its own, all at once; the stop flag is read
    while they run (a stop kills them all)."""
    import subprocess
    import tempfile

    from hil.rig import stop as hil_stop

    kids = []
    try:
        for call in calls:
            code = (
                "import os, sys; from hil.rig.children import die_with_parent; "
                "die_with_parent(int(sys.argv[1])); "
                f"from hil.loop.kernels import compile_kernels, compile_part; {call}"
            )
            err = tempfile.TemporaryFile()
            kids.append((subprocess.Popen(
                [sys.executable, "-c", code, str(os.getpid())],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=err,
            ), err))  # fmt: skip
        while any(k.poll() is None for k, _ in kids):
            hil_stop.check("while compiling kernels")
            time.sleep(poll_s)
        hil_stop.check("while compiling kernels")
        for child, err in kids:
            if child.returncode != 0:
                err.seek(0)
                tail = err.read().decode(errors="replace").strip().splitlines()[-1:] or [
                    "no output"
                ]
                raise RuntimeError(
                    f"compiling the kernels failed (exit {child.returncode}): {tail[0]}"
                )
    finally:
        for child, err in kids:
            if child.poll() is None:
                child.kill()
                child.wait()
            err.close()

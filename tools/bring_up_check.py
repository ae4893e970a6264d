#!/usr/bin/env python3
"""Runs every command of ``docs/bench-bring-up.md``, verbatim, on ``bench-sim.toml``.

The guide's own advice: try the whole sequence on the software plant behind the real serial path
first. Its ``hil rig new --from bench my-bench.toml`` becomes
``hil rig new --from bench-sim my-bench.toml``; every other command runs as written, in a
fresh folder (``profiles`` linked to the checkout's), with ``hil`` from this interpreter's
environment, one bash process each, and ``y`` answered to every confirmation a bench campaign
asks. Prints per command its exit code, wall time and last line; exits 1 if any failed.

    python tools/bring_up_check.py [--skip-long] [--json] [--work DIR]

``--skip-long`` leaves out the commands that take more than ~15 s (``design --tune``, the
40-run campaign, the identification sweeps, the fit and its check; the tuned rig file is then a
plain copy).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GUIDE = ROOT / "docs" / "bench-bring-up.md"
LONG = ("--tune", "thesis-experiment.toml", "identify sweep", "hil fit")
"""Commands of more than ~15 s here (the tune takes ~25 min, the 40-run campaign ~1.5 min, each
sweep ~17-50 s, the fit ~1 min and its check, which needs the fit): what ``--skip-long`` leaves
out."""


def commands(text: str) -> list[str]:
    """The lines of the guide's ``sh`` blocks, in order."""
    out = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        out += [ln.strip() for ln in block.splitlines() if ln.strip()]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-long", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument(
        "--work", type=Path, help="an empty folder to work in (default: a new one, kept)"
    )
    args = ap.parse_args()
    if args.work:
        args.work.mkdir(parents=True, exist_ok=True)
        work = args.work
    else:
        work = Path(tempfile.mkdtemp(prefix="bring-up-"))
    (work / "profiles").symlink_to(ROOT / "profiles")
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    env["HIL_RUNS"] = str(work / "runs")
    results = []
    for line in commands(GUIDE.read_text()):
        m = re.fullmatch(r"(\w+)=(\S+)", line)
        if m:  # a variable the next commands use
            env[m.group(1)] = m.group(2)
            results.append({"command": line, "exit": 0, "wall_s": 0.0, "last": "(set)"})
            continue
        run = line.replace("--from bench ", "--from bench-sim ")
        if args.skip_long and any(k in run for k in LONG):
            if "--write my-bench-tuned.toml" in run:
                shutil.copy(work / "my-bench.toml", work / "my-bench-tuned.toml")
            results.append({"command": line, "exit": None, "wall_s": 0.0, "last": "(skipped)"})
            continue
        t0 = time.perf_counter()
        proc = subprocess.run(
            ["bash", "-c", run],
            cwd=work,
            env=env,
            input="y\n" * 200,
            capture_output=True,
            text=True,
        )
        lines = (proc.stdout + proc.stderr).strip().splitlines()
        results.append(
            {
                "command": line,
                "exit": proc.returncode,
                "wall_s": round(time.perf_counter() - t0, 1),
                "last": lines[-1][:160] if lines else "",
            }
        )
        if not args.json:
            r = results[-1]
            print(f"exit {r['exit']}  {r['wall_s']:7.1f} s  {line}\n    {r['last']}", flush=True)
    failed = [r for r in results if r["exit"] not in (0, None)]
    if args.json:
        print(json.dumps({"folder": str(work), "results": results, "failed": len(failed)}))
    else:
        print(f"{len(results) - len(failed)} of {len(results)} ok; folder {work}")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()

"""``hil fit`` on hidden plants: per seed, the guide's runs recorded on bench-sim with every
fitted parameter moved within +-30 % (tools/hidden_plant.py), the fit's wall time beside a bare
reference loop of the same run, and each parameter's error against the truth.

    python tools/bench_fit.py [--seeds 1 2 3 4 5]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import hidden_plant  # noqa: E402

GUIDE = ("noise", "sweep-az", "sweep-el", "friction-az", "friction-el", "run-az", "run-el")


def reference_loop_s(n: int = 3_000_000) -> float:
    """A bare Python loop's time in this run (the machine's speed now)."""
    t = time.perf_counter()
    x = 0.0
    for i in range(n):
        x += i * 1e-9
    return time.perf_counter() - t


def one(seed: int) -> dict:
    with tempfile.TemporaryDirectory() as d:
        out = Path(d)
        truth = hidden_plant.record(seed, out)
        ref = reference_loop_s()
        t = time.perf_counter()
        res = subprocess.run(
            [sys.executable, "-m", "hil.cli", "fit", *[str(out / f"{n}.mcap") for n in GUIDE],
             "--rig", str(hidden_plant.SHIPPED), "--out", str(out / "fitted.toml"), "--json"],
            capture_output=True, text=True, check=True,
        )  # fmt: skip
        wall = time.perf_counter() - t
    fit = json.loads(res.stdout)["parameters"]
    errors = {}
    for n, e in fit.items():
        if n in truth:
            errors[n] = 100 * (e["value"] / truth[n] - 1)
    return {"seed": seed, "fit_s": wall, "reference_loop_s": ref, "errors_pct": errors}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    args = ap.parse_args()
    rows = [one(s) for s in args.seeds]
    names = sorted({n for r in rows for n in r["errors_pct"]})
    print(f"{'parameter':<16}" + "".join(f"  seed {r['seed']:>2}" for r in rows) + "   worst")
    for n in names:
        vals = [r["errors_pct"].get(n, float("nan")) for r in rows]
        print(
            f"{n:<16}" + "".join(f" {v:>+7.2f}%" for v in vals) + f" {max(map(abs, vals)):>7.2f}%"
        )
    print("fit wall s     " + "".join(f" {r['fit_s']:>8.1f}" for r in rows))
    print("reference s    " + "".join(f" {r['reference_loop_s']:>8.2f}" for r in rows))


if __name__ == "__main__":
    main()

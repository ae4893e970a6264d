"""Can one standard PII2 design give both Table 3.2 rows it governs, within the margin tolerance?

The thesis keeps the load torque estimator's speed-loop gains equal to the standard controller's
(3.4.2), so one (kp, ki, kv) per axis sets two rows of Table 3.2. This searches PII2 designs
(crossover rule kp = J w_c, ki = kp w_c / ri, kv = kp (w_c / rv)^2) on the rig's loop model, keeps
those whose standard and lte margins are within +-6 deg / +-2 dB of the thesis's (3.4.1, 3.4.2),
and scores each by the worst cell of the two rows, predicted from the loop model's response to
the bearing's Coulomb square wave (hil.control.loop_model.friction_error_std: within 2 % of the
simulated runs for the standard controller). Prints the best designs and how many put all ten
cells within +-30 %.

    python tools/table32_feasibility.py --axis el [--rig FILE] [--top N]

Takes a few minutes per axis (every design's margins on the full discrete loop).
"""

from __future__ import annotations

import argparse
import itertools
import math
import warnings
from pathlib import Path

from hil.thesis import THESIS_MARGINS
from hil.control.loop_model import analyze, friction_error_std
from hil.config.rigfile import load_rig
from hil.thesis import FREQUENCIES_HZ, REFERENCES
from hil.control.tuning import standard_gains, with_values

ROOT = Path(__file__).resolve().parents[1]
ROWS = ("standard", "lte")


def evaluate(spec, axis: str) -> dict | None:
    """Margins and predicted cells of both rows; None when a margin is out of tolerance."""
    out = {}
    for name in ROWS:
        a = analyze(name, axis, spec)
        pm, gm = THESIS_MARGINS[(axis, name)]
        if not a.stable or abs(a.phase_margin_deg - pm) > 6 or abs(a.gain_margin_db - gm) > 2:
            return None
        cells = [1e6 * friction_error_std(name, axis, spec, f) for f in FREQUENCIES_HZ]
        thesis = [REFERENCES["table-3.2"][(axis, name, f)] for f in FREQUENCIES_HZ]
        out[name] = (a.phase_margin_deg, a.gain_margin_db, [c / t for c, t in zip(cells, thesis)])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--axis", choices=("az", "el"), required=True)
    ap.add_argument("--rig", default=str(ROOT / "profiles" / "rigs" / "simulated.toml"))
    ap.add_argument("--top", type=int, default=5)
    args = ap.parse_args()
    warnings.filterwarnings("ignore")  # python-control's above-Nyquist notes
    spec = load_rig(args.rig).spec
    J = getattr(spec.axes, args.axis).inertia_kgm2
    found = []
    grid = list(itertools.product(range(36, 64, 4), (1.5, 2, 3, 4, 6, 8), (2, 2.5, 3, 4, 6)))
    for fc, ri, rv in grid:
        trial = with_values(spec, "standard", args.axis, **standard_gains(J, fc, ri, rv))
        r = evaluate(trial, args.axis)
        if r is None:
            continue
        worst = max(abs(math.log(x)) for name in ROWS for x in r[name][2])
        found.append((worst, (fc, ri, rv), r))
    found.sort(key=lambda x: x[0])
    within = sum(1 for w, _, _ in found if w <= math.log(1.3))
    print(
        f"{args.axis}: {len(grid)} PII2 designs, {len(found)} with both rows' margins within "
        f"+-6 deg / +-2 dB, {within} with all ten cells within +-30 % of Table 3.2"
    )
    for worst, (fc, ri, rv), r in found[: args.top]:
        print(f"  fc {fc} Hz, ri {ri}, rv {rv}: worst cell x{math.exp(worst):.2f}")
        for name in ROWS:
            pm, gm, ratios = r[name]
            print(
                f"    {name:<9} PM {pm:5.1f} GM {gm:4.1f}  ours/thesis "
                + " ".join(f"{x:4.2f}" for x in ratios)
            )


if __name__ == "__main__":
    main()

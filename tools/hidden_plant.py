"""A hidden plant for testing ``hil fit`` (tests/test_fit.py, tools/bench_fit.py): the shipped
bench-sim rig with every fitted parameter perturbed within +-30 % by a seed, the runs the
bring-up guide asks for recorded on it, and the logs rewritten as a bench would have them.

    python tools/hidden_plant.py SEED OUT_DIR     # writes OUT_DIR/hidden.toml and the logs
"""

from __future__ import annotations

import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import tomlkit

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "profiles" / "rigs" / "bench-sim.toml"
SPREAD = 0.30
RUN_RATE_RADPS = 0.5  # the stabilization runs' bearing rates (1 Hz, 9.5 deg p-p: 0.52 rad/s)
HELD_OUT = (
    ("standard", "az", "yaw-2hz"), ("lte", "az", "yaw-2hz"), ("accel-loop", "az", "yaw-2hz"),
    ("sdf-lqr", "az", "yaw-2hz"), ("standard", "el", "pitch-2hz"), ("lte", "el", "pitch-2hz"),
    ("accel-loop", "el", "pitch-2hz"), ("sdf-lqr", "el", "pitch-2hz"),
)  # fmt: skip
"""Held-out runs: the thesis's four controllers on two profiles the fit does not see."""


def hidden_values(seed: int) -> dict[str, float]:
    """Every fitted parameter with a non-zero shipped value times U(0.7, 1.3); the stiction
    kept >= the Coulomb friction (the rig file's rule)."""
    from hil.fit.parameters import PARAMETERS, read_values

    data = tomllib.loads(SHIPPED.read_text())
    names = [p.name for p in PARAMETERS]
    shipped = dict(zip(names, read_values(data, names)))
    rng = np.random.default_rng(seed)
    out = {}
    for n in names:
        f = rng.uniform(1 - SPREAD, 1 + SPREAD)
        if shipped[n] != 0.0:
            out[n] = shipped[n] * f
    for axis in ("az", "el"):
        out[f"{axis}.stiction"] = max(out[f"{axis}.stiction"], out[f"{axis}.coulomb"])
    return out


def hidden_rig(seed: int, path: Path) -> dict[str, float]:
    """Write the hidden rig file; returns its true parameter values."""
    from hil.fit.parameters import write_values

    values = hidden_values(seed)
    data = tomllib.loads(SHIPPED.read_text())
    write_values(data, values)
    data["name"] = f"hidden plant, seed {seed}"
    path.write_text(tomlkit.dumps(data))
    return values


def guide_commands(rig: Path, out: Path, seed: int) -> list[list[str]]:
    """The bring-up guide's recordings (docs/bench-bring-up.md, step 8)."""
    r = ["--rig", str(rig), "--seed", str(seed)]
    cmds = [["identify", "noise", *r, "--duration", "10", "--out", str(out / "noise"),
             "--log", str(out / "noise.mcap")]]  # fmt: skip
    for axis, prof in (("az", "yaw-1hz"), ("el", "pitch-1hz")):
        cmds += [
            ["identify", "sweep", "--axis", axis, *r, "--points", "60", "--plot",
             str(out / f"sweep-{axis}.png"), "--log", str(out / f"sweep-{axis}.mcap")],
            ["identify", "friction", "--axis", axis, *r, "--log", str(out / f"friction-{axis}.mcap")],
            ["run", "--axis", axis, "--controller", "standard", "--profile", prof, *r,
             "--duration", "10", "--log", str(out / f"run-{axis}.mcap")],
        ]  # fmt: skip
    return cmds


def held_out_commands(rig: Path, out: Path, seed: int) -> list[list[str]]:
    return [
        ["run", "--axis", axis, "--controller", c, "--profile", prof, "--rig", str(rig),
         "--seed", str(seed), "--duration", "10", "--log", str(out / f"held-{c}-{axis}.mcap")]
        for c, axis, prof in HELD_OUT
    ]  # fmt: skip


def as_bench(src: Path, dst: Path, rig_text: str) -> None:
    """The log as a bench would have it: truth columns NaN, the embedded rig file replaced by
    the shipped one (the user's guess), every other record kept."""
    from hil.loop.replay import rows_of
    from hil.record import layout as R
    from hil.record.mcap_read import read_run
    from hil.record.mcap_write import McapRunLog

    topics, meta = read_run(src)
    run = dict(meta["run"]) | {"rig_toml": rig_text, "rig_file": str(SHIPPED)}
    rows = rows_of(topics[R.TICK_TOPIC])
    rows[:, R.TRUTH0 : R.TRUTH0 + len(R.TRUTH_FIELDS)] = np.nan
    log = McapRunLog(dst, run, with_truth=True)
    for name, data in meta.items():
        if name not in ("run", "events"):
            log.add_metadata(name, data)
    for k in range(0, len(rows), 1000):
        log.consume(np.ascontiguousarray(rows[k : k + 1000]))
    log.close()


def record(seed: int, out: Path, held_out: bool = False) -> dict[str, float]:
    """Record the guide's runs (and the held-out ones) on the hidden plant into ``out/raw``,
    rewrite them as bench logs into ``out``; returns the true values."""
    from click.testing import CliRunner

    from hil.cli.main import main as cli

    raw = out / "raw"
    raw.mkdir(parents=True, exist_ok=True)
    truth = hidden_rig(seed, out / "hidden.toml")
    cmds = guide_commands(out / "hidden.toml", raw, seed)
    if held_out:
        cmds += held_out_commands(out / "hidden.toml", raw, seed)
    for cmd in cmds:
        res = CliRunner().invoke(cli, cmd)
        if res.exit_code != 0:
            raise RuntimeError(f"hil {' '.join(cmd)}: exit {res.exit_code}: {res.output[-400:]}")
    text = SHIPPED.read_text()
    for p in sorted(raw.glob("*.mcap")):
        as_bench(p, out / p.name, text)
    (out / "truth.json").write_text(json.dumps(truth, indent=1))
    return truth


if __name__ == "__main__":
    record(int(sys.argv[1]), Path(sys.argv[2]), held_out="--held-out" in sys.argv)

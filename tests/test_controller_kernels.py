"""The compiled controller kernels (hil.control.kernels) against the Python laws they are
compiled from: bit for bit, on every registered built-in kind and both axes, through saturation,
invalid-array fallbacks and returns, and friction-gate switches."""

from __future__ import annotations

import numpy as np
import pytest

from hil.config.controllers import configured
from hil.config.paths import profiles_dir
from hil.config.rigfile import load_rig
from hil.control.design import make_controller
from hil.control.kernels import CompiledController, pack

RIG = load_rig(profiles_dir() / "rigs" / "simulated.toml").spec
KINDS = [n for n in configured(RIG) if not n.startswith("test-")]  # the shipped kinds


def _inputs(n: int, seed: int):
    """Rates and accelerations with bursts large enough to saturate, an array invalid in
    windows, and a bearing that turns, stops and reverses (the friction gate engages and
    releases)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    rate = 0.02 * np.sin(2 * np.pi * 1.0 * t) + 1e-3 * rng.standard_normal(n)
    rate[1500:1600] += 2.0  # a burst into the torque limit
    accel = np.gradient(rate, 1e-3) + 0.05 * rng.standard_normal(n)
    valid = np.ones(n, dtype=bool)
    valid[700:760] = False
    valid[2100:2103] = False
    angle = 0.05 * np.sin(2 * np.pi * 0.5 * t) * (t < 2.5)
    ref = np.where(t > 2.8, 0.01, 0.0)
    return rate, accel, valid, angle, ref


@pytest.mark.parametrize("axis", ["az", "el"])
@pytest.mark.parametrize("name", KINDS)
def test_kernel_matches_the_python_law_bit_for_bit(name, axis):
    ref = make_controller(name, axis, RIG, 1e-3)
    law = pack(make_controller(name, axis, RIG, 1e-3))
    assert law is not None, f"{name} has no compiled form"
    ctl = CompiledController(law, ref)
    rate, accel, valid, angle, rref = _inputs(3200, 7)
    modes = set()
    for k in range(rate.size):
        args = (float(rate[k]), float(accel[k]), bool(valid[k]), float(rref[k]))
        u_ref = ref.step(*args, rel_angle=float(angle[k]))
        u = ctl.step(*args, rel_angle=float(angle[k]))
        assert u == u_ref or (u != u and u_ref != u_ref), (name, axis, k, u, u_ref)
        assert ctl.mode == ref.mode, (name, axis, k)
        modes.add(ref.mode)
    if name != "standard":
        assert 1 in modes  # the fallback ran, and the law came back
    ctl.reset()
    assert ctl.torque == 0.0 and ctl.mode == 0


def test_an_unknown_law_has_no_compiled_form():
    class Other:
        mode = 0

    assert pack(Other()) is None

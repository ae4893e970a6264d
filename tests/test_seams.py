"""The seams between layers: only the protocols cross them (no private attributes of another
layer's objects, no probing with hasattr), and the kernels hand plain Python numbers to the
pure-Python code above them."""

import ast
from pathlib import Path

import numpy as np

from hil.profiles.loader import at_rest
from hil.rig.interface import RawSample, Rig, TickSource, VirtualClock, WallClock
from hil.estimation.sensing import InertialSensing
from tests.conftest import ROOT

CLOCK_FIELDS = ("period", "realtime", "lateness_ns", "wake_ns", "skipped", "tick")


def test_the_sensing_kernel_hands_python_floats_and_bools_downstream(sim_rig):
    s = InertialSensing(sim_rig.spec)
    x = RawSample()
    x.gyro_dps[:] = [0.1, 0.2, 0.3]
    x.encoder_counts[:] = [1000, 2000]
    s.update(x, np.zeros(100))
    for name in ("rate_az", "accel_az", "rate_el", "accel_el", "angle_az", "angle_el"):
        assert type(getattr(s, name)) is float, name  # not numpy.float64
    assert all(type(a) is float for a in s.alpha)
    assert type(s.accel_valid_az) is bool and type(s.accel_valid_el) is bool


def test_every_clock_and_rig_offers_what_the_scheduler_uses(sim_rig):
    from drivers.nidaq import DaqSampleClock
    from drivers.simulated import SimulatedRig

    for clock in (VirtualClock(1e-3, lambda: None), WallClock(1e-3)):
        assert isinstance(clock, TickSource)
        assert all(hasattr(clock, f) for f in CLOCK_FIELDS)
    assert VirtualClock(1e-3, lambda: None).realtime is False and WallClock(1e-3).realtime
    assert DaqSampleClock.realtime is True
    rig = SimulatedRig(sim_rig.spec, at_rest(), 1)
    assert isinstance(rig, Rig) and rig.diagnostics() == {} and rig.last_volts == (0.0, 0.0)


def _private_foreign_accesses(path: Path) -> list[str]:
    """``obj._name`` where obj is not ``self``/``cls`` (another object's private attribute)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if (
            isinstance(node, ast.Attribute)
            and node.attr.startswith("_")
            and not node.attr.startswith("__")
        ):
            base = node.value
            if isinstance(base, ast.Name) and base.id in ("self", "cls"):
                continue
            if isinstance(base, ast.Call) and getattr(base.func, "id", None) == "super":
                continue  # a subclass extending its own base's method
            if isinstance(base, ast.Name) and base.id in ("os", "sys"):  # os._exit, sys._getframe
                continue
            out.append(f"{path.name}:{node.lineno} .{node.attr}")
    return out


def test_drivers_use_only_the_public_side_of_hil_objects():
    found = [
        a for p in sorted((ROOT / "drivers").glob("*.py")) for a in _private_foreign_accesses(p)
    ]
    assert found == []


def test_nothing_probes_a_rig_or_clock_with_hasattr():
    for p in sorted((ROOT / "hil").rglob("*.py")):
        tree = ast.parse(p.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "hasattr":
                target = ast.unparse(node.args[0])
                assert not any(w in target for w in ("rig", "clock")), f"{p.name}: {target}"


def test_compute_time_covers_the_push_and_the_loop_thread_runs_no_consumer(sim_rig):
    # a record storage whose put costs 400 us: the tick's compute time must include it (it
    # is the loop thread's work), and a storage-backed stream hands no block to a consumer
    import time

    from drivers.simulated import SimulatedRig
    from hil.record import layout as R
    from hil.loop.fused_loop import FusedLoop
    from hil.loop.safety import SafetyMonitor
    from hil.loop.scheduler import Scheduler

    class SlowStorage:
        rows = 0
        timing = []

        def put(self, row):
            end = time.perf_counter_ns() + 400_000
            while time.perf_counter_ns() < end:
                pass
            SlowStorage.rows += 1

        def put_timing(self, trow):
            SlowStorage.timing.append(trow.copy())

        def take(self):
            raise AssertionError("the loop thread took a block for a consumer")

        def close(self):
            pass

    rig = SimulatedRig(sim_rig.spec, at_rest(), 1)
    stream = R.RecordStream([], storage=SlowStorage(), block_rows=10)
    sched = Scheduler(rig, FusedLoop(sim_rig.spec), stream, 50, SafetyMonitor(sim_rig.spec))
    sched.run()
    stream.close()
    comp = sched.timing.compute_ns[:50]
    assert (comp >= 400_000).all()  # us: the push is inside the measured compute
    assert SlowStorage.rows == 50 and len(SlowStorage.timing) == 50
    assert all(t[2] >= 400 for t in SlowStorage.timing)  # and on the timing channel


def test_the_shadow_pass_leaves_the_loop_and_its_rows_untouched(sim_rig):
    # the warm pass before each deadline steps copies of the loop and the safety monitor on the
    # last sample: the real loop's rows must be what they are without it, to the bit
    from drivers.simulated import SimulatedRig
    from hil.profiles.loader import find_profile
    from hil.loop.fused_loop import FusedLoop
    from hil.loop.safety import SafetyMonitor
    from hil.loop.scheduler import Scheduler
    from hil.record.layout import N_FIELDS, RecordStream
    from hil.rig.interface import RawSample

    spec = sim_rig.spec
    rig = SimulatedRig(spec, find_profile("yaw-1hz").base_arrays(), 1)
    plain, warmed = FusedLoop(spec, "sdf-lqr"), FusedLoop(spec, "sdf-lqr")
    sched = Scheduler(rig, warmed, RecordStream([]), 10, SafetyMonitor(spec))
    sample = RawSample()
    shadow = sched.shadow_pass(sample)
    row_a, row_b = np.zeros(N_FIELDS), np.zeros(N_FIELDS)
    rig.arm()
    rig.activate()
    for _ in range(3000):
        rig.tick_source.wait()
        rig.read(sample)
        shadow()  # as the clock runs it: on the last sample, before this tick's step
        shadow()
        warmed.step(sample, row_b)
        plain.step(sample, row_a)
        assert row_a.tobytes() == row_b.tobytes()
        rig.write(plain.volts_az, plain.volts_el)
    assert np.abs(row_a).max() > 0  # the run did something

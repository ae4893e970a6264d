"""The machine-independent numerics a run is built from: hil.portable_math (sin, cos, tan, exp,
log), hil.portable_linalg (the array's least-squares map, the LQR's Lyapunov steps) and
hil.control.filter_sections (the controllers' filters), each against the library it replaces,
and the rule that nothing on a run's path calls the CPU-dependent ones."""

import math
import re

import numpy as np
import pytest
from scipy import signal

from hil import portable_linalg as pl
from hil import portable_math as pm
from hil.control import filter_sections as fsec
from tests.conftest import ROOT

RNG = np.random.default_rng(20261222)


def _ulps(got, ref):
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    return np.abs(got - ref) / np.spacing(np.abs(ref))


# libm is within ~0.5 ulp of the correctly rounded value and fdlibm's kernels within ~0.5-1, so
# two such results differ by at most 1 ulp (tan = sin/cos: 3); a wrong constant or reduction
# shows as thousands (measured: a dropped reduction term gave 2209 ulp at |x| ~ 3000)
@pytest.mark.parametrize("span", [1.0, 10.0, 3000.0, 1e5])
def test_sin_cos_tan_are_within_an_ulp_of_libm(span):
    x = RNG.uniform(-span, span, 100_000)
    assert _ulps(pm.sin(x), [math.sin(v) for v in x]).max() <= 1
    assert _ulps(pm.cos(x), [math.cos(v) for v in x]).max() <= 1
    assert _ulps(pm.tan(x), [math.tan(v) for v in x]).max() <= 3


@pytest.mark.parametrize("lo,hi", [(-745.0, -700.0), (-700.0, 700.0), (-1.0, 1.0), (-1e-9, 1e-9)])
def test_exp_is_within_an_ulp_of_libm(lo, hi):
    x = RNG.uniform(lo, hi, 100_000)
    assert _ulps(pm.exp(x), [math.exp(v) for v in x]).max() <= 1


def test_log_log10_and_power_are_within_ulps_of_libm():
    x = np.exp(RNG.uniform(-700, 700, 20_000))
    assert max(_ulps(pm.log(v), math.log(v)) for v in x) <= 1
    assert max(_ulps(pm.log10(v), math.log10(v)) for v in x) <= 2
    # exp(y log x) carries log's rounding times |y log x| into the result: ~1e-14 here
    y = RNG.uniform(-3, 3, 2000)
    got = pm.power(7.5, y)
    assert np.max(np.abs(got / np.power(7.5, y) - 1)) < 1e-14


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_special_values():
    assert pm.sin(0.0) == 0.0 and pm.cos(0.0) == 1.0 and pm.exp(0.0) == 1.0 and pm.log(1.0) == 0.0
    assert math.isnan(pm.sin(math.inf)) and math.isnan(pm.cos(math.nan))
    assert (
        pm.exp(math.inf) == math.inf and pm.exp(-math.inf) == 0.0 and math.isnan(pm.exp(math.nan))
    )
    assert pm.log(0.0) == -math.inf and math.isnan(pm.log(-1.0)) and pm.log(math.inf) == math.inf


def test_known_bits():
    """The results as bits, recorded once: the same on any machine, since only additions,
    multiplications, divisions, floor and ldexp (all exactly rounded by IEEE 754) make them."""
    assert float(pm.sin(1.0)).hex() == "0x1.aed548f090ceep-1"
    assert float(pm.cos(3.0)).hex() == "-0x1.fae04be85e5d2p-1"
    assert float(pm.sin(2500.123)).hex() == "-0x1.1a9ecd8652e47p-1"
    assert float(pm.tan(-2.5)).hex() == "0x1.7e79b4e00bb14p-1"
    assert float(pm.exp(-700.5)).hex() == "0x1.4ff475c68ca02p-1011"
    assert float(pm.exp(0.001)).hex() == "0x1.0041919b7ee34p+0"
    assert float(pm.log(0.3)).hex() == "-0x1.34378fcbda721p+0"


def test_scalar_array_and_compiled_forms_give_the_same_bits():
    from numba import njit

    pm.register()

    @njit
    def compiled(x, out):
        for i in range(x.size):
            out[i, 0] = pm.sin(x[i])
            out[i, 1] = pm.cos(x[i])
            out[i, 2] = pm.exp(0.1 * x[i])
            out[i, 3] = pm.tan(x[i])

    x = RNG.uniform(-3000, 3000, 20_000)
    out = np.empty((x.size, 4))
    compiled(x, out)
    arrays = [pm.sin(x), pm.cos(x), pm.exp(0.1 * x), pm.tan(x)]
    for j, a in enumerate(arrays):
        assert np.array_equal(out[:, j], a)
    for v, row in zip(x[:200], out[:200]):
        assert [
            float(pm.sin(v)),
            float(pm.cos(v)),
            float(pm.exp(0.1 * v)),
            float(pm.tan(v)),
        ] == list(row)


def test_pinv_is_the_least_squares_inverse():
    for _ in range(30):
        D = RNG.standard_normal((16, 12)) @ np.diag(10 ** RNG.uniform(-3, 3, 12))
        ref = np.linalg.pinv(D)
        # LAPACK's SVD and this QR both reach ~1e-15 of the result's scale times the condition
        # number (up to 1e6 here)
        assert np.max(np.abs(pl.pinv(D) - ref)) <= 1e-9 * np.max(np.abs(ref))
    with pytest.raises(np.linalg.LinAlgError):
        pl.pinv(np.zeros((4, 2)))


def test_solve_and_lyapunov():
    A = RNG.standard_normal((6, 6)) + 6 * np.eye(6)
    B = RNG.standard_normal((6, 2))
    np.testing.assert_allclose(A @ pl.solve(A, B), B, atol=1e-12)
    np.testing.assert_allclose(pl.matmul(A, B), A @ B, rtol=1e-13, atol=1e-13)
    S = -np.diag([1.0, 2.0, 3.0]) + 0.3 * RNG.standard_normal((3, 3))
    M = np.eye(3)
    P = pl.lyapunov(S, M)
    np.testing.assert_allclose(S.T @ P + P @ S + M, 0.0, atol=1e-12)


def _response(sos, fs):
    f = np.linspace(0.1, 0.499 * fs, 2000)
    return signal.sosfreqz(sos, worN=f, fs=fs)[1]


@pytest.mark.parametrize("fs", [1000.0, 5000.0])
def test_butterworth_is_scipys_order_selection_and_design(fs):
    for _ in range(40):
        wp = RNG.uniform(5, 0.3 * fs)
        ws = min(wp * RNG.uniform(1.2, 3), 0.49 * fs)
        gp, gs = RNG.uniform(0.5, 3), RNG.uniform(20, 80)
        order, wn = signal.buttord(wp, ws, gp, gs, fs=fs)
        ref = signal.butter(order, wn, fs=fs, output="sos")
        got = fsec.butterworth_lowpass(wp, ws, gp, gs, fs)
        assert got.shape == ref.shape
        # the same sections to rounding (scipy's tan/arctan round trip and root finding: ~1e-12)
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)


def test_binomial_q_is_the_bilinear_transform_of_its_analog_filter():
    """Against the closed form H = 1 / (tau s + 1)^n at s = 2 fs j tan(w / 2), the bilinear
    transform's frequency map, and scipy's bilinear + tf2sos: scipy finds the n-fold pole as a
    polynomial root, which costs it ~eps^(1/n) (1.5e-8 measured), so it gets that tolerance."""
    for fs in (1000.0, 5000.0):
        for n in (1, 2, 3, 4):
            hz = RNG.uniform(5, 0.3 * fs)
            tau = 1 / (2 * np.pi * hz)
            f = np.linspace(0.1, 0.499 * fs, 2000)
            s = 2 * fs * 1j * np.tan(np.pi * f / fs)
            exact = 1 / (tau * s + 1) ** n
            got = fsec.binomial_lowpass(hz, n, fs)
            h = signal.sosfreqz(got, worN=f, fs=fs)[1]
            assert np.max(np.abs(h - exact)) < 1e-12
            den = np.poly1d([1.0])
            for _ in range(n):
                den = den * np.poly1d([tau, 1.0])
            b, a = signal.bilinear([1.0], den.coeffs, fs=fs)
            assert np.max(np.abs(_response(signal.tf2sos(b, a), fs) - _response(got, fs))) < 1e-7


def test_notch_is_scipys_iirnotch():
    for _ in range(40):
        fs = 1000.0
        hz, q = RNG.uniform(1, 0.45 * fs), RNG.uniform(0.3, 30)
        b, a = signal.iirnotch(hz, q, fs=fs)
        np.testing.assert_allclose(
            fsec.notch(hz, q, fs), signal.tf2sos(b, a), rtol=1e-9, atol=1e-12
        )


# the modules a simulated run's numbers come from: the plant, the sensing, the filters and laws,
# the profiles' motions, the rig's build; a call to the C library's or numpy's transcendental
# functions, LAPACK or BLAS in them would make the run's bytes depend on the CPU again
RUN_PATH = [
    "hil/plant",
    "hil/estimation/sensing.py",
    "hil/estimation/kalman.py",
    "hil/estimation/kinematics.py",
    "hil/loop",
    "hil/control/laws.py",
    "hil/control/kernels.py",
    "hil/control/kinds",
    "hil/control/friction_feedforward.py",
    "hil/control/design.py",
    "hil/control/filter_sections.py",
    "hil/profiles/tables.py",
    "hil/profiles/kinds/chirp.py",
    "hil/profiles/kinds/sinusoid.py",
    "hil/profiles/kinds/sines.py",
    "hil/profiles/kinds/random.py",
    "drivers",
]
FORBIDDEN = re.compile(
    r"\b(math|np|numpy)\.(sin|cos|tan|exp|expm1|log|log10|log2|log1p|power|pow|arctan2?|atan2?"
    r"|arcsin|arccos|asin|acos|sinh|cosh|tanh|hypot|cbrt)\(|np\.linalg\.(?!eigvals)|\.dot\("
    r"|(?<!`)scipy\.(linalg|signal)|from scipy import (linalg|signal)"
    r"|\*\*\s*(\d*\.\d|\([^)]*/)"  # a float power: libm's pow (an int power of 2 is exact)
)
ALLOWED = {  # (file, why): a use whose result never reaches a tick
    "hil/estimation/kinematics.py": "solve()/rate_magnitudes(): the Python reference forms",
    "hil/control/kinds/sdf_lqr.py": "eigvals: the design's reported poles and a stability test",
}


def test_nothing_on_a_runs_path_calls_cpu_dependent_numerics():
    hits = []
    for entry in RUN_PATH:
        path = ROOT / entry
        for f in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
            rel = str(f.relative_to(ROOT))
            for i, line in enumerate(f.read_text().splitlines(), 1):
                code = line.split("#")[0]
                if FORBIDDEN.search(code) and not code.strip().startswith(('"', "'")):
                    hits.append(f"{rel}:{i}: {line.strip()}")
    unexplained = [h for h in hits if h.split(":")[0] not in ALLOWED]
    assert not unexplained, "\n".join(unexplained)


def test_the_rule_sees_a_libm_call():
    for line in ("s = math.sin(a)", "y = np.exp(x)", "p = k ** (t / T)", "w = q ** 0.5",
                 "P = np.linalg.pinv(D)", "from scipy import signal", "v = A.dot(x)"):  # fmt: skip
        assert FORBIDDEN.search(line), line
    for line in ("s = pm.sin(a)", "lsb = 20.0 / 2**bits", "f(*args, **kwargs)", "``scipy.signal``"):
        assert not FORBIDDEN.search(line), line


def test_every_module_compiling_portable_math_stamps_its_cache_with_it():
    """numba keys a cached kernel on its own file only: a module whose kernels inline
    hil.portable_math must drop its cache when that file changes (hil.kernel_cache)."""
    missing = []
    for f in sorted((ROOT / "hil").rglob("*.py")) + sorted((ROOT / "drivers").rglob("*.py")):
        text = f.read_text()
        if "pm.register()" in text and "cache=True" in text:
            stamped = "drop_if_stale(" in text and "hil/portable_math.py" in text
            if not stamped:
                missing.append(str(f.relative_to(ROOT)))
    assert not missing, missing

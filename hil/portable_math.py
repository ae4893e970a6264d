"""sin, cos, tan, exp and log whose bits are the same on every machine.

The C library's and numpy's transcendental functions are accurate to an ulp or so, but not the
same ulp everywhere: glibc picks an implementation by CPU feature (``__sin_fma`` where the CPU
has FMA, another where it has not), numpy has AVX-512 versions of its own, and arm64 has its own
libm. A simulated run uses thousands of them a tick, so "same seed, same bytes" held per machine
only. These are fdlibm's algorithms (Sun Microsystems' freely distributable libm, as FreeBSD's
msun keeps it): a Cody-Waite argument reduction and minimax polynomials, evaluated in plain
IEEE-754 double additions, multiplications and divisions, which every machine rounds alike
(numba's LLVM contracts nothing into FMA unless told to; CPython and numpy evaluate one operation
at a time). The error is under 1 ulp against the correctly rounded value for the arguments a run
meets (the reduction is exact to |x| < 2^20 pi/2 ~ 1.6e6 rad and degrades slowly beyond).

Each function takes a float or a numpy array and is written once for both: branches are
arithmetic selections (multiplications by exact 0/1 weights), so numpy evaluates it element by
element with the same operations as a scalar call. The numba kernels compile the same functions
(:func:`register`); nothing else in the package may call ``math.sin``, ``np.exp`` and the like
on a value that reaches a run (a test greps for them).
"""

from __future__ import annotations

import math

import numpy as np

# argument reduction by pi/2: pi/2 as three 33-bit parts, each with its tail (fdlibm e_rem_pio2.c)
_INVPIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_PIO2_3T = 8.47842766036889956997e-32

# sin(x) ~ x + S1 x^3 + ... on [-pi/4, pi/4] (fdlibm k_sin.c)
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10

# cos(x) ~ 1 - x^2/2 + C1 x^4 + ... on [-pi/4, pi/4] (fdlibm k_cos.c)
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11

# exp: x = k ln2 + r, |r| <= ln2/2, and a Remez rational form of exp(r) (fdlibm e_exp.c)
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INVLN2 = 1.44269504088896338700e00
_P1 = 1.66666666666666019037e-01
_P2 = -2.77777777770155933842e-03
_P3 = 6.61375632143793436117e-05
_P4 = -1.65339022054652515390e-06
_P5 = 4.13813679705723846039e-08
_EXP_LO = -746.0  # exp underflows to 0 below ~ -745.13
_EXP_HI = 710.0  # and overflows to inf above ~ 709.78

# log(1 + f) = 2s + s R(s^2), s = f / (2 + f) (fdlibm e_log.c)
_LG1 = 6.666666666666735130e-01
_LG2 = 3.999999999940941908e-01
_LG3 = 2.857142874366239149e-01
_LG4 = 2.222219843214978396e-01
_LG5 = 1.818357216161805012e-01
_LG6 = 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01
_SQRT_HALF = 0.70710678118654752440


def _reduce(x):
    """x = n pi/2 + (y0 + y1), |y0 + y1| <= ~pi/4: (n, y0, y1), n a float holding an integer.

    fdlibm's medium-range reduction with its second and third refinements always applied (they
    only add accuracy), so the same operations run for every argument."""
    fn = np.floor(x * _INVPIO2 + 0.5)
    r = x - fn * _PIO2_1  # exact: fn * _PIO2_1 has at most 53 bits for |fn| < 2^20
    t = r
    r = t - fn * _PIO2_2  # the second 33 bits of pi/2 (its tail _PIO2_2T = _PIO2_3 + _PIO2_3T)
    t = r
    w = fn * _PIO2_3
    r = t - w
    w = fn * _PIO2_3T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    return fn, y0, y1


def _ksin(x, y):
    """sin(x + y) for |x + y| <= ~pi/4, y the tail of x (fdlibm __kernel_sin, iy = 1)."""
    z = x * x
    w = z * z
    r = _S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)
    v = z * x
    return x - ((z * (0.5 * y - v * r) - y) - v * _S1)


def _kcos(x, y):
    """cos(x + y) for |x + y| <= ~pi/4, y the tail of x (fdlibm __kernel_cos, FreeBSD form)."""
    z = x * x
    w = z * z
    r = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


def _quadrant(fn, s, c, shift):
    """s or c by the quadrant (fn + shift) mod 4, with its sign: sin, cos, -sin, -cos."""
    q = fn + shift
    q = q - 4.0 * np.floor(q * 0.25)  # 0, 1, 2 or 3
    odd = q - 2.0 * np.floor(q * 0.5)  # 0 or 1: the weights are exact, so is the selection
    sign = 1.0 - 2.0 * np.floor(q * 0.5)
    return sign * (s * (1.0 - odd) + c * odd)


def sin(x):
    """sin(x), the same bits on every machine (fdlibm s_sin.c)."""
    fn, y0, y1 = _reduce(x)
    return _quadrant(fn, _ksin(y0, y1), _kcos(y0, y1), 0.0)


def cos(x):
    """cos(x), the same bits on every machine (fdlibm s_cos.c)."""
    fn, y0, y1 = _reduce(x)
    return _quadrant(fn, _ksin(y0, y1), _kcos(y0, y1), 1.0)


def tan(x):
    """tan(x) as sin(x) / cos(x): within 2 ulp, the same bits on every machine."""
    fn, y0, y1 = _reduce(x)
    s = _ksin(y0, y1)
    c = _kcos(y0, y1)
    return _quadrant(fn, s, c, 0.0) / _quadrant(fn, s, c, 1.0)


def exp(x):
    """exp(x), the same bits on every machine (fdlibm e_exp.c; 2^k applied by ldexp, exact)."""
    x = np.minimum(np.maximum(x, _EXP_LO), _EXP_HI)
    k = np.floor(x * _INVLN2 + 0.5)
    hi = x - k * _LN2_HI  # exact for |k| < 2^11: _LN2_HI has 32 bits
    lo = k * _LN2_LO
    r = hi - lo
    t = r * r
    c = r - t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5))))
    y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi)
    return np.ldexp(y, _as_int(k))


def _as_int(k):
    if isinstance(k, np.ndarray):
        return k.astype(np.int64)  # a NaN's garbage exponent scales a NaN: still NaN
    return int(k) if k == k else 0


def log(x: float) -> float:
    """Natural log of a positive float, the same bits on every machine (fdlibm e_log.c; the
    exponent split by frexp, exact). Scalars only: no run takes the log of an array."""
    if not x > 0.0:
        return math.nan if x != 0.0 else -math.inf
    if math.isinf(x):
        return x
    m, e = math.frexp(x)  # x = m 2^e, 0.5 <= m < 1
    if m < _SQRT_HALF:
        m *= 2.0
        e -= 1
    f = m - 1.0  # sqrt(1/2) <= 1 + f < sqrt(2)
    k = float(e)
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    R = t2 + t1
    hfsq = 0.5 * f * f
    return k * _LN2_HI - ((hfsq - (s * (hfsq + R) + k * _LN2_LO)) - f)


def log10(x: float) -> float:
    """log10(x) = log(x) / ln 10 (within 2 ulp), the same bits on every machine."""
    return log(x) / _LN10


def power(x: float, y):
    """x ** y for x > 0 as exp(y log x), the same bits on every machine; y a float or array."""
    return exp(y * log(x))


_LN10 = 2.30258509299404568402
_REGISTERED = False


def register() -> None:
    """Let numba kernels call :func:`sin`, :func:`cos`, :func:`tan` and :func:`exp` (compiled
    from these same functions, inlined). Idempotent; imports numba, so it is the kernels'
    modules that call it, not this one."""
    global _REGISTERED
    if _REGISTERED:
        return
    from numba import types
    from numba.extending import overload, register_jitable

    for f in (_reduce, _ksin, _kcos, _quadrant, sin, cos, tan):
        register_jitable(inline="always")(f)

    @overload(_as_int, inline="always")
    def _as_int_scalar(k):
        if isinstance(k, types.Float):
            return lambda k: int(k)
        return None

    register_jitable(inline="always")(exp)
    _REGISTERED = True

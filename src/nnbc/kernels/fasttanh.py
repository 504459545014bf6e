"""A branch-free ``tanh`` in plain floating-point arithmetic, for the NN compensators.

Why: the C library's ``tanh`` (what ``math.tanh`` compiles to in numba) is a scalar call
of about 14 ns on these machines; the NN loops take 44 per sample.  :func:`tanh` below
has no calls and no data-dependent branches (selects only; compiled with numba's
``error_model="numpy"``, so its divisions carry no zero check: the divisors are never 0),
so LLVM vectorises a loop of it (AVX2 / AVX-512), without Intel SVML and without
``fastmath``.

Bit-for-bit reproducible: it uses only IEEE-754 ``+ - * /``, comparisons, ``abs``,
``copysign`` and a float-to-int conversion, all exact operations that
plain Python (``NUMBA_DISABLE_JIT=1``) performs identically, so the compiled and the
uncompiled paths agree bit for bit, scalar or vectorised (no fused multiply-add: numba
does not contract without ``fastmath``).

Accuracy against the C library's ``tanh``: at most 3 units in the last place over the
whole real line (tests/kernels/test_fasttanh.py checks 2e6 points): ``|x| < 0.625``: Cephes'
rational approximation ``x + x z P(z)/Q(z)``, ``z = x^2``; otherwise
``(1 - t) / (1 + t)`` with ``t = exp(-2|x|)``, the exponential by Cody-Waite range
reduction ``t = 2^-k exp(-r)``, ``|r| <= ln2/2``, a degree-13 Taylor polynomial and the
binary digits of ``k``; ``|x| >= 22`` gives exactly ``+-1``.  NaN gives NaN.
"""

from __future__ import annotations

import math

from numba import njit

# Cephes tanh.c, |x| < 0.625
_P0 = -9.64399179425052238628e-1
_P1 = -9.92877231001918586564e1
_P2 = -1.61468768441708447952e3
_Q0 = 1.12811678491632931402e2
_Q1 = 2.23548839060100448583e3
_Q2 = 4.84406305325125486048e3
# Cody-Waite split of ln 2 (fdlibm)
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
_YMAX = 44.0  # 2|x| beyond which tanh(x) rounds to +-1
# 1/k! for the Taylor polynomial of exp(-r), r in [-ln2/2, ln2/2]
_F = tuple(1.0 / math.factorial(k) for k in range(14))


@njit(cache=True, error_model="numpy", inline="always")
def tanh(x):
    """``tanh(x)``, branch-free; see the module docstring for accuracy."""
    ax = abs(x)
    # small |x|: rational approximation
    z = x * x
    num = (_P0 * z + _P1) * z + _P2
    den = ((z + _Q0) * z + _Q1) * z + _Q2
    small = x + x * z * (num / den)
    # large |x|: (1 - t) / (1 + t), t = exp(-y)
    y = 2.0 * ax
    if not y < _YMAX:  # also NaN: keeps k in [0, 64]
        y = _YMAX
    k = int(y * _INV_LN2 + 0.5)
    fk = float(k)
    r = (y - fk * _LN2_HI) - fk * _LN2_LO  # exp(-y) = 2^-k exp(-r)
    q = -r
    poly = _F[13]
    poly = poly * q + _F[12]
    poly = poly * q + _F[11]
    poly = poly * q + _F[10]
    poly = poly * q + _F[9]
    poly = poly * q + _F[8]
    poly = poly * q + _F[7]
    poly = poly * q + _F[6]
    poly = poly * q + _F[5]
    poly = poly * q + _F[4]
    poly = poly * q + _F[3]
    poly = poly * q + _F[2]
    poly = poly * q + _F[1]
    poly = poly * q + _F[0]
    # 2^-k by its binary digits (k <= 64): exact multiplications by powers of two,
    # selects only, so the loop vectorises (no gather)
    t = poly
    t = t * (0.5 if k & 1 else 1.0)
    t = t * (0.25 if k & 2 else 1.0)
    t = t * (0.0625 if k & 4 else 1.0)
    t = t * (0.00390625 if k & 8 else 1.0)
    t = t * (1.52587890625e-05 if k & 16 else 1.0)
    t = t * (2.3283064365386963e-10 if k & 32 else 1.0)
    t = t * (5.421010862427522e-20 if k & 64 else 1.0)
    large = math.copysign((1.0 - t) / (1.0 + t), x)
    out = small if ax < 0.625 else large
    if x != x or x == 0.0:  # NaN; and +-0 keeps its sign
        out = x
    return out


#: Below this |x| :func:`tanh` is the rational approximation alone (:func:`tanh_small`).
SMALL = 0.625


@njit(cache=True, error_model="numpy", inline="always")
def tanh_small(x):
    """:func:`tanh` for ``|x| < SMALL`` (and NaN, +-0): the same bits, a tenth of the work
    (Cephes' rational approximation only).  Wrong for larger ``|x|``: callers must know
    their arguments are in range."""
    z = x * x
    num = (_P0 * z + _P1) * z + _P2
    den = ((z + _Q0) * z + _Q1) * z + _Q2
    return x + x * z * (num / den)

"""Branch-free exp and sincos for numba loops that LLVM can vectorise (no libm calls).

``math.exp``, ``math.sin`` and ``math.cos`` are calls into libm: a loop that uses
them runs one element at a time (about 7 ns for a sin + cos pair here). The
polynomials below are fdlibm's (``e_exp.c``, ``k_sin.c``, ``k_cos.c``) with
Cody-Waite range reduction and selects instead of branches, so a loop over terms
compiles to AVX2/AVX-512 code (about 1.2 ns per exp and 2 ns per sincos pair,
docs/performance.md). Callers must compile with ``error_model="numpy"``: numba's
default Python error model guards the division in :func:`exp_neg` against zero,
and that branch alone stops vectorisation.

Accuracy (tests/_kernels/test_fastmath.py): :func:`exp_neg` within 1 ulp of libm on
``[-708, 0]``; :func:`sincos` within 2.3e-16 absolute for ``|x| <= 2**20``. Results
are not bit-identical to libm (about 85% of values are); float32 callers evaluate in
float64 and round, which matches ``expf``/``sinf``/``cosf`` except in rare
double-rounding cases (one float32 ulp).
"""

from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["exp_neg", "sincos", "bits_as_float64"]


@intrinsic
def bits_as_float64(typingctx, x):
    """The float64 whose IEEE bits are the int64 ``x`` (a bitcast, vectorisable)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.float64))

    return sig, codegen


_LOG2E = 1.4426950408889634
# ln 2 = _LN2_HI + _LN2_LO, _LN2_HI with 32 significant bits: k * _LN2_HI is exact.
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
# Remez polynomial of r (e^r + 1)/(e^r - 1) - 2 on |r| <= ln(2)/2 (fdlibm e_exp.c).
_P1 = 1.66666666666666019037e-01
_P2 = -2.77777777770155933842e-03
_P3 = 6.61375632143793436117e-05
_P4 = -1.65339022054652515390e-06
_P5 = 4.13813679705723846039e-08
#: Below this, exp_neg returns 0 (exp(-708) = 3.3e-308, just above the smallest normal).
EXP_NEG_MIN = -708.0


@njit(cache=True, inline="always")
def exp_neg(x):
    """``exp(x)`` for ``x <= 0``; 0 for ``x < -708`` (and for NaN).

    ``x = k ln2 + r`` with ``|r| <= ln(2)/2``; ``e^r`` from fdlibm's rational
    approximation; ``2^k`` built from its exponent bits (k in [-1022, 0]).
    """
    xc = x if x > EXP_NEG_MIN else EXP_NEG_MIN
    kf = np.floor(xc * _LOG2E + 0.5)
    hi = xc - kf * _LN2_HI
    lo = kf * _LN2_LO
    r = hi - lo
    t = r * r
    c = r - t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5))))
    y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi)
    scale = bits_as_float64((np.int64(kf) + 1023) << 52)
    return y * scale if x >= EXP_NEG_MIN else 0.0


# sin and cos on |r| <= pi/4 (fdlibm k_sin.c, k_cos.c).
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11
_TWO_OVER_PI = 6.36619772367581382433e-01
# pi/2 in three parts, the first two with 33 significant bits (fdlibm pio2_1, pio2_2,
# pio2_3): k * _PIO2_1 and k * _PIO2_2 are exact for |k| < 2**20.
_PIO2_1 = 1.57079632673412561417e+00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21


@njit(cache=True, inline="always")
def sincos(x):
    """``(sin x, cos x)`` for finite ``|x| <= 2**20`` (larger: slowly growing error).

    ``x = k pi/2 + r`` (Cody-Waite, three parts of pi/2), the polynomials on ``r``,
    and the quadrant ``k mod 4`` chosen by selects and signs, not branches.
    """
    kf = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - kf * _PIO2_1) - kf * _PIO2_2) - kf * _PIO2_3
    z = r * r
    sp = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    cp = w + (((1.0 - w) - hz) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))))
    q = np.int64(kf)
    odd = (q & 1) != 0
    s = cp if odd else sp
    c = sp if odd else cp
    # quadrant q mod 4: sin is (s, c, -s, -c), cos is (c, -s, -c, s)
    return s * np.float64(1 - (q & 2)), c * np.float64(1 - ((q + 1) & 2))

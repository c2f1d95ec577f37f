"""Branch-free atan2 and lat-long angles for numba loops that LLVM can vectorise (no libm calls).

``math.atan2`` and ``math.acos`` are libm calls: a loop that uses them runs one element
at a time (about 18 ns per pair here, a third of a bump reference sample). :func:`atan2`
is fdlibm's ``s_atan.c`` (its four reduction intervals, 11-term polynomial and hi/lo
constants) with the interval and the quadrant chosen by selects instead of branches, so
a loop over directions compiles to AVX2/AVX-512 code (about 1.5 ns per atan2).
Callers must compile with ``error_model="numpy"`` (numba's default error model guards
the division against zero, and that branch alone stops vectorisation).

Accuracy (tests/_kernels/test_latlong.py): within 1 ulp of libm's ``atan2`` for finite
arguments (about 82 % of values are bit-identical), signed zeros as libm's (the sign
bits choose the quadrant: ``atan2(+-0, -0) = +-pi``, ``atan2(+-0, +0) = +-0``).
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["atan2", "latlong_angles"]

# fdlibm s_atan.c: atan of the interval ends 0.5, 1, 1.5, inf in two parts, and the
# polynomial of atan(t) = t - t (s1 + s2) on |t| <= 7/16.
_H0, _H1, _H2, _H3 = (4.63647609000806093515e-01, 7.85398163397448278999e-01, 9.82793723247329054082e-01,
                      1.57079632679489655800e+00)
_L0, _L1, _L2, _L3 = (2.26987774529616870924e-17, 3.06161699786838301793e-17, 1.39033110312309984516e-17,
                      6.12323399573676603587e-17)
_A0, _A1, _A2, _A3, _A4, _A5 = (3.33333333333329318027e-01, -1.99999999998764832476e-01, 1.42857142725034663711e-01,
                                -1.11111104054623557880e-01, 9.09088713343650656196e-02, -7.69187620504482999495e-02)
_A6, _A7, _A8, _A9, _A10 = (6.66107313738753120669e-02, -5.83357013379057348645e-02, 4.97687799461593236017e-02,
                            -3.65315727442169155270e-02, 1.62858201153657823623e-02)
# pi in two parts (fdlibm e_atan2.c).
_PI = 3.1415926535897931160e+00
_PI_LO = 1.2246467991473531772e-16


@njit(cache=True, inline="always", error_model="numpy")
def _atan_nonneg(x):
    """``atan(x)`` for ``x >= 0`` (``inf`` gives pi/2): fdlibm's reduction to |t| <= 7/16 by selects."""
    b0 = x >= 0.4375
    b1 = x >= 0.6875
    b2 = x >= 1.1875
    b3 = x >= 2.4375
    num = 2.0 * x - 1.0 if b0 else x
    den = 2.0 + x if b0 else 1.0
    hi = _H0 if b0 else 0.0
    lo = _L0 if b0 else 0.0
    num = x - 1.0 if b1 else num
    den = x + 1.0 if b1 else den
    hi = _H1 if b1 else hi
    lo = _L1 if b1 else lo
    num = x - 1.5 if b2 else num
    den = 1.0 + 1.5 * x if b2 else den
    hi = _H2 if b2 else hi
    lo = _L2 if b2 else lo
    num = -1.0 if b3 else num
    den = x if b3 else den
    hi = _H3 if b3 else hi
    lo = _L3 if b3 else lo
    t = num / den
    z = t * t
    w = z * z
    s1 = z * (_A0 + w * (_A2 + w * (_A4 + w * (_A6 + w * (_A8 + w * _A10)))))
    s2 = w * (_A1 + w * (_A3 + w * (_A5 + w * (_A7 + w * _A9))))
    # hi = lo = 0 below 7/16: t - t (s1 + s2), as fdlibm's first branch.
    return hi - ((t * (s1 + s2) - lo) - t)


@njit(cache=True, inline="always", error_model="numpy")
def atan2(y, x):
    """``atan2(y, x)`` in ``[-pi, pi]`` for finite ``x, y`` (module docstring)."""
    ay = abs(y)
    ax = abs(x)
    z = _atan_nonneg(ay / ax if ax > 0.0 else (0.0 if ay == 0.0 else 1.0e300))
    # Sign bits, not comparisons: -0 picks the quadrant as libm does.
    neg_y = math.copysign(1.0, y) < 0.0
    near = -z if neg_y else z
    far = _PI - (z - _PI_LO)
    far = -far if neg_y else far
    return far if math.copysign(1.0, x) < 0.0 else near


@njit(cache=True, inline="always", error_model="numpy")
def latlong_angles(rx, ry, rz):
    """Longitude ``phi = atan2(x, -z)`` and polar angle ``theta`` from +y of a direction (any
    length) as :mod:`fourtex.bump.envmap` maps it: ``theta = atan2(|(x, z)|, y)``, which
    equals ``acos(y / |r|)`` without its loss of precision near the poles."""
    return atan2(rx, -rz), atan2(math.sqrt(rx * rx + rz * rz), ry)

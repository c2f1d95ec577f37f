"""Periodic bilinear taps on one packed pyramid level: the innermost loop of every CPU sampler.

Texel centres sit at integer continuous coordinates (docs/design.md §1),
so a lookup at ``x`` blends texels ``floor(x)`` and ``floor(x) + 1`` (mod the level
width), likewise in y. Levels are rows ``off .. off + w*h`` of a packed ``(P, C)``
array (:class:`fourtex.sampling.filters.common.PackedLevels`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fourtex._kernels.simd import load4


@njit(cache=True, inline="always")
def wrap_index(i, n):
    """``i % n`` (in ``[0, n)``; ``n > 0``), without the integer division when ``i`` is
    already in range (a 64-bit division costs tens of cycles)."""
    return i if 0 <= i < n else i % n


@njit(cache=True, inline="always")
def _lerp2(data, a0, a1, b0, b1, c, fx, fy):
    """Channel ``c`` of the bilinear blend of rows a0, a1 (top) and b0, b1 (bottom)."""
    top = data[a0, c] + fx * (data[a1, c] - data[a0, c])
    bot = data[b0, c] + fx * (data[b1, c] - data[b0, c])
    return top + fy * (bot - top)


@njit(cache=True, inline="always")
def store4(out, n, s0, s1, s2, s3):
    """``out[n, :C] = (s0, s1, s2, s3)[:C]``, C = out.shape[1] <= 4: register channels to a row."""
    C = out.shape[1]
    out[n, 0] = s0
    if C > 1:
        out[n, 1] = s1
        if C > 2:
            out[n, 2] = s2
            if C > 3:
                out[n, 3] = s3


# long: inlined into every filter's inner loop with its accumulators as scalars; a NamedTuple
# of taps would be built per lookup (docs/choices.md "Kernel arguments").
@njit(cache=True, inline="always")
def bilerp4(data, off, w, h, wf, hf, x, y, wt, s0, s1, s2, s3):
    """``(s0, s1, s2, s3) + wt * bilinear(level, x, y)``, channel by channel, for ``|x| <= wf``, ``|y| <= hf``.

    ``data[off:off + w*h]`` is the level (``w``, ``h`` ints; ``wf``, ``hf`` the same
    sizes as floats of the data dtype, so float32 arithmetic stays float32); texel
    centres are at integer (x, y); both axes wrap periodically. Callers whose
    coordinates are already in range (trilinear's ``s * w - 0.5`` with ``s`` in
    ``[0, 1]``) skip the division-based wrap of :func:`bilerp_acc`: one conditional
    add instead. Channels travel in registers (an accumulator array costs a store and
    a load per channel and tap); channels beyond ``data.shape[1]`` (at most 4) are
    returned unchanged. That is why it takes 13 scalars: an inlined per-tap step whose
    accumulators are arguments and results; a NamedTuple of them would be rebuilt per tap
    (docs/choices.md,
    "Kernel arguments: NamedTuples at the entry, plain arrays in the steps (issue 8)").
    """
    if x < 0:
        x = x + wf
    if y < 0:
        y = y + hf
    fx0 = np.floor(x)
    fy0 = np.floor(y)
    fx = x - fx0
    fy = y - fy0
    ix = int(fx0)
    iy = int(fy0)
    if ix >= w:  # x rounded up to exactly w
        ix -= w
    if iy >= h:
        iy -= h
    ix1 = ix + 1
    if ix1 == w:
        ix1 = 0
    iy1 = iy + 1
    if iy1 == h:
        iy1 = 0
    a0 = off + iy * w + ix
    a1 = off + iy * w + ix1
    b0 = off + iy1 * w + ix
    b1 = off + iy1 * w + ix1
    C = data.shape[1]
    s0 += wt * _lerp2(data, a0, a1, b0, b1, 0, fx, fy)
    if C > 1:
        s1 += wt * _lerp2(data, a0, a1, b0, b1, 1, fx, fy)
        if C > 2:
            s2 += wt * _lerp2(data, a0, a1, b0, b1, 2, fx, fy)
            if C > 3:
                s3 += wt * _lerp2(data, a0, a1, b0, b1, 3, fx, fy)
    return s0, s1, s2, s3


@njit(cache=True, inline="always")
def bilerp_acc(data, off, w, h, wf, hf, x, y, wt, acc):
    """``acc += wt * bilinear(level, x, y)`` at continuous texel coords (any finite x, y).

    As :func:`bilerp4` (same arithmetic), after wrapping ``x`` into ``[0, wf]`` with a
    division; ``acc`` has ``data.shape[1]`` (at most 4) entries. Rounding can leave the
    wrapped ``x`` a hair below 0 (``x`` just under a multiple of ``wf``):
    :func:`bilerp4`'s conditional add then brings it back into the level.
    """
    x = x - np.floor(x / wf) * wf
    y = y - np.floor(y / hf) * hf
    z = wt - wt
    # 0 + v is v: accumulating afterwards gives the bits of accumulating in place.
    v = bilerp4(data, off, w, h, wf, hf, x, y, wt, z, z, z, z)
    for c in range(acc.shape[0]):
        acc[c] += v[c]


@njit(cache=True, inline="always")
def split_weights(wt, tx, ty):
    """``wt`` split into the bilinear weights ``(w00, w01, w10, w11)`` of fractions ``tx``
    (across) and ``ty`` (down), by differences so the four add up to ``wt`` to rounding.
    The same operations for scalars and :class:`fourtex._kernels.simd.Lanes4` lanes."""
    wy1 = wt * ty
    wy0 = wt - wy1
    w01 = wy0 * tx
    w00 = wy0 - w01
    w11 = wy1 * tx
    w10 = wy1 - w11
    return w00, w01, w10, w11


@njit(cache=True, inline="always")
def tap4(data, off, wL, hL, ix0, iy0, qx, qy, wt):
    """``wt * bilinear(level, ix0 + qx, iy0 + qy)``, all four lanes of a texel at once.

    ``data`` is (P, 4), channels zero-padded to 4 (``pack_levels(..., lanes=4)``); the
    level is ``data[off:off + wL*hL]``; ``(ix0, iy0)`` an integer texel (any int64;
    wrapped), ``(qx, qy)`` an offset from it (finite, ``|q| < 2**62``) in the data dtype.
    Keeping the position as integer + small offset preserves float32 accuracy on big
    levels. Both axes wrap. Returns a :class:`fourtex._kernels.simd.Lanes4` whose lanes
    are the per-channel sums ``w00 t00 + w01 t01 + w10 t10 + w11 t11`` (in that order).
    """
    fx = np.floor(qx)
    fy = np.floor(qy)
    tx = qx - fx
    ty = qy - fy
    jx = ix0 + int(fx)
    jy = iy0 + int(fy)
    jx = wrap_index(jx, wL)
    jy = wrap_index(jy, hL)
    jx1 = jx + 1 if jx + 1 < wL else 0
    jy1 = jy + 1 if jy + 1 < hL else 0
    w00, w01, w10, w11 = split_weights(wt, tx, ty)
    r0 = off + jy * wL
    r1 = off + jy1 * wL
    return (w00 * load4(data, 4 * (r0 + jx)) + w01 * load4(data, 4 * (r0 + jx1)) + w10 * load4(data, 4 * (r1 + jx))
            + w11 * load4(data, 4 * (r1 + jx1)))

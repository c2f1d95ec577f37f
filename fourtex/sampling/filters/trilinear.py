"""``point`` and ``trilinear`` filters on the conventional box pyramid (docs/design.md §7).

``trilinear``: LOD from the footprint's major axis, ``lod = clamp(log2(2 sigma l1),
0, Lmax)`` (``= log2(l1)`` of docs/design.md §6 at the default ``sigma = 0.5``; scaling by
``2 sigma`` makes a wider pixel filter pick a blurrier level), one bilinear lookup on
levels ``floor(lod)`` and ``floor(lod) + 1``, blended linearly by ``frac(lod)``.
Blurs rather than aliases for anisotropic footprints.

``point``: nearest texel of level 0 (no filtering at all: the aliasing baseline);
with ``mipmap=True`` the nearest texel of level ``round(lod)`` instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex._kernels.bilinear import bilerp4, store4
from fourtex._kernels.linalg import major_axis
from fourtex._kernels.threads import for_row_blocks
from fourtex.sampling.filters.common import check_precision, packed_levels
from fourtex.sampling.filters.contract import Contract, Filter, FilterOptions, NoOptions, Variant, option
from fourtex.sampling.filters.registry import FILTERS
from fourtex.sampling.footprint import MIN_AXIS, footprint, wrap_unit

__all__ = ["TRILINEAR", "POINT", "PointOptions", "trilinear_lod"]


def trilinear_lod(J, n_levels: int, sigma: float = 0.5):
    """LOD (N,) used by ``trilinear``/``point(mipmap=True)`` and validity mask (N,)."""
    fp = footprint(np.asarray(J, dtype=np.float64) * (2.0 * sigma), n_levels=n_levels)
    return fp.lod, fp.valid


class _Lookup(NamedTuple):
    """Level sizes and constants of a trilinear lookup, in the data dtype (so float32
    lookups stay float32).

    Attributes
    ----------
    sizes : ndarray (n_levels, >= 2), data dtype
        Level width and height (columns 0 and 1), texels.
    half : data dtype
        0.5: texel centres sit at integer continuous coordinates.
    one : data dtype
        1.0.
    """

    sizes: np.ndarray
    half: float
    one: float


@njit(cache=True, inline="always")
def _level_blend(lod, nl):
    """The levels ``L0 = floor(lod)`` and ``L1 = L0 + 1`` (both clamped to the last) and the
    blend ``f`` towards L1 (0 on the last level), ``f`` in the dtype of ``lod``."""
    fl = np.floor(lod)
    L0 = int(fl)
    f = lod - fl  # stays in the data dtype (lod - L0 would promote to float64)
    if L0 >= nl - 1:
        L0 = nl - 1
        f = lod - lod
    return L0, min(L0 + 1, nl - 1), f


@njit(cache=True, inline="always")
def _trilinear_at(data, offs, ws, hs, sizes, half, one, sw, tw, lod):
    """Channel sums (4, unused ones 0) of the trilinear lookup at wrapped ``(sw, tw)``
    in ``[0, 1]`` and LOD ``lod`` in ``[0, Lmax]`` (all in the data dtype)."""
    L0, L1, f = _level_blend(lod, ws.shape[0])
    z = one - one
    wf = sizes[L0, 0]
    hf = sizes[L0, 1]
    s0, s1, s2, s3 = bilerp4(data, offs[L0], ws[L0], hs[L0], wf, hf, sw * wf - half, tw * hf - half,
                             one - f, z, z, z, z)
    if f > 0:
        wf = sizes[L1, 0]
        hf = sizes[L1, 1]
        s0, s1, s2, s3 = bilerp4(data, offs[L1], ws[L1], hs[L1], wf, hf, sw * wf - half, tw * hf - half,
                                 f, s0, s1, s2, s3)
    return s0, s1, s2, s3


@njit(cache=True, nogil=True)
def _trilinear_fused(pyr, lk, s, t, J, k2s, lmax, out):
    """The whole ``trilinear`` filter per row: validity, LOD, wrap and the two taps.

    s, t (N,) and J (N, 2, 2) float64 as given; ``k2s = 2 sigma``; ``lmax`` the last
    level. The LOD is ``clamp(log2(max(l1, MIN_AXIS)), 0, lmax)`` of ``k2s * J`` with
    ``l1`` from :func:`fourtex._kernels.linalg.major_axis` (the bits of
    :func:`fourtex.sampling.footprint.footprint`'s ``l1`` without the singular vectors,
    angle and the 14 arrays trilinear never reads: that setup was two thirds of the
    filter's time, docs/performance.md). Wrap and LOD are computed in float64, then
    rounded to the data dtype, exactly as the separate steps did (``np.floor``: numba's
    ``math.floor`` returns an int64, which overflows from 2**63 on). Invalid rows
    (non-finite s, t or ``k2s * J``) are left as they are (0).
    """
    data, offs, ws, hs = pyr.data, pyr.offsets, pyr.widths, pyr.heights
    sizes, half, one = lk.sizes, lk.half, lk.one
    ty = data.dtype.type
    for n in range(s.shape[0]):
        a = J[n, 0, 0] * k2s
        b = J[n, 0, 1] * k2s
        c = J[n, 1, 0] * k2s
        d = J[n, 1, 1] * k2s
        sn = s[n]
        tn = t[n]
        if not (np.isfinite(a) and np.isfinite(b) and np.isfinite(c) and np.isfinite(d)
                and np.isfinite(sn) and np.isfinite(tn)):
            continue
        l1 = max(major_axis(a, b, c, d), MIN_AXIS)
        lod = min(max(math.log2(l1), 0.0), lmax)
        s0, s1, s2, s3 = _trilinear_at(data, offs, ws, hs, sizes, half, one, ty(sn - np.floor(sn)),
                                       ty(tn - np.floor(tn)), ty(lod))
        store4(out, n, s0, s1, s2, s3)


@njit(cache=True)
def trilinear_kernel(data, offs, ws, hs, fsizes, sw, tw, lod, ok, out):
    """out[n] = lerp(bilerp(level L0), bilerp(level L0 + 1), frac(lod)) for the ``ok`` rows
    (the form the ``fourier`` filter's MIP part calls, with its own LOD).

    sw, tw wrapped normalised coordinates in [0, 1]; lod in [0, Lmax]; fsizes
    (n_levels, 4): level sizes as floats of the data dtype, then 0.5 and 1.0.
    """
    half = fsizes[0, 2]
    one = fsizes[0, 3]
    for n in range(sw.shape[0]):
        if ok[n]:
            s0, s1, s2, s3 = _trilinear_at(data, offs, ws, hs, fsizes, half, one, sw[n], tw[n], lod[n])
            store4(out, n, s0, s1, s2, s3)


@njit(cache=True)
def _point_kernel(pyr, sw, tw, level, ok, out):
    """out[n] = the texel of level ``level[n]`` under (sw, tw) (wrapped, in [0, 1])."""
    for n in range(sw.shape[0]):
        if not ok[n]:
            continue
        L = level[n]
        w = pyr.widths[L]
        h = pyr.heights[L]
        ix = int(np.floor(sw[n] * w))  # texel i covers s in [i/w, (i+1)/w)
        iy = int(np.floor(tw[n] * h))
        if ix >= w:
            ix = w - 1
        if iy >= h:
            iy = h - 1
        r = pyr.offsets[L] + iy * w + ix
        for c in range(pyr.data.shape[1]):
            out[n, c] = pyr.data[r, c]


def _prepare(texture, s, t, J, sigma, precision):
    dtype = check_precision(precision)
    packed = packed_levels(texture, dtype)
    lod, ok = trilinear_lod(J, len(packed.widths), sigma)
    ok &= np.isfinite(s) & np.isfinite(t)
    sw = np.where(ok, wrap_unit(s), 0.0)
    tw = np.where(ok, wrap_unit(t), 0.0)
    return dtype, packed, lod, ok, sw, tw


def _run_trilinear(texture, s, t, J, opts: NoOptions, *, sigma: float, precision: str) -> np.ndarray:
    """Trilinear MIP lookup on ``texture.box_levels()`` (module docstring); sigma scales the LOD.

    Returns (N, C) float64; rows with non-finite s, t or J are 0 (the footprint's
    ``valid`` is False).
    """
    dtype = check_precision(precision)
    packed = packed_levels(texture, dtype)
    sizes = np.stack([packed.widths, packed.heights], axis=1).astype(dtype)
    lk = _Lookup(sizes, dtype(0.5), dtype(1.0))
    out = np.zeros((s.shape[0], packed.data.shape[1]), dtype=dtype)
    J = np.ascontiguousarray(J)
    lmax = float(len(packed.widths) - 1)

    def run(a, b):
        _trilinear_fused(packed, lk, s[a:b], t[a:b], J[a:b], 2.0 * sigma, lmax, out[a:b])

    for_row_blocks(run, s.shape[0])
    return out.astype(np.float64)


@dataclass(frozen=True)
class PointOptions(FilterOptions):
    """Options of ``point``.

    Attributes
    ----------
    mipmap : bool
        Read level ``round(lod)`` (the trilinear LOD) instead of level 0.
    """

    mipmap: bool = option(False, "bool")


def _run_point(texture, s, t, J, opts: PointOptions, *, sigma: float, precision: str) -> np.ndarray:
    """Nearest-texel lookup: level 0, or level ``round(lod)`` with ``mipmap``; J and sigma
    matter only with ``mipmap`` (non-finite J still marks a row invalid, output 0)."""
    dtype, packed, lod, ok, sw, tw = _prepare(texture, s, t, J, sigma, precision)
    level = np.rint(lod).astype(np.int64) if opts.mipmap else np.zeros(sw.shape[0], np.int64)
    out = np.zeros((sw.shape[0], packed.data.shape[1]), dtype=dtype)
    _point_kernel(packed, sw, tw, level, ok, out)
    return out.astype(np.float64)


POINT = FILTERS.register("point", Filter(
    "point", _run_point, PointOptions, summary="the nearest level-0 texel (mipmap: of level round(LOD))",
    contract=Contract(convex=True, wide="ignored", centre="nearest"),
    variants=(Variant("mipmap", (("mipmap", True),), Contract(convex=True, wide="top-level", centre="nearest")),)))
TRILINEAR = FILTERS.register("trilinear", Filter(
    "trilinear", _run_trilinear, summary="bilinear on the two box-pyramid levels around the major axis's LOD",
    contract=Contract(convex=True, wide="top-level", centre="bilinear")))

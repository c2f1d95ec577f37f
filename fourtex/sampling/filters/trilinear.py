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

from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex._kernels.bilinear import bilerp_acc
from fourtex.sampling.filters.common import PackedLevels, check_coords, check_precision, check_sigma, packed_levels
from fourtex.sampling.filters.registry import FILTERS
from fourtex.sampling.footprint import footprint, wrap_unit

__all__ = ["sample_trilinear", "sample_point", "trilinear_lod"]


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
def _level_blend(l, nl):
    """The levels ``L0 = floor(l)`` and ``L1 = L0 + 1`` (both clamped to the last) and the
    blend ``f`` towards L1 (0 on the last level), ``f`` in the dtype of ``l``."""
    fl = np.floor(l)
    L0 = int(fl)
    f = l - fl  # stays in the data dtype (l - L0 would promote to float64)
    if L0 >= nl - 1:
        L0 = nl - 1
        f = l - l
    return L0, min(L0 + 1, nl - 1), f


@njit(cache=True)
def _trilinear_kernel(pyr, lk, sw, tw, lod, ok, out):
    """out[n] = lerp(bilerp(level L0), bilerp(level L0 + 1), frac(lod)) for the ``ok`` rows.

    pyr a PackedLevels; lk a `_Lookup` in the data dtype; sw, tw wrapped normalised
    coordinates in [0, 1]; lod in [0, Lmax] (all in the data dtype). The arrays are
    taken out of the NamedTuples once: reading them per pixel costs reference counting
    (about 25% of the loop).
    """
    data, offs, ws, hs = pyr.data, pyr.offsets, pyr.widths, pyr.heights
    sizes, half, one = lk.sizes, lk.half, lk.one
    nl = ws.shape[0]
    C = data.shape[1]
    tmp = np.zeros(C, dtype=data.dtype)
    for n in range(sw.shape[0]):
        if not ok[n]:
            continue
        L0, L1, f = _level_blend(lod[n], nl)
        for c in range(C):
            tmp[c] = 0
        wf = sizes[L0, 0]
        hf = sizes[L0, 1]
        bilerp_acc(data, offs[L0], ws[L0], hs[L0], wf, hf, sw[n] * wf - half, tw[n] * hf - half, one - f, tmp)
        if f > 0:
            wf = sizes[L1, 0]
            hf = sizes[L1, 1]
            bilerp_acc(data, offs[L1], ws[L1], hs[L1], wf, hf, sw[n] * wf - half, tw[n] * hf - half, f, tmp)
        for c in range(C):
            out[n, c] = tmp[c]


@njit(cache=True)
def trilinear_kernel(data, offs, ws, hs, fsizes, sw, tw, lod, ok, out):
    """:func:`_trilinear_kernel` on flat arrays (the form the ``fourier`` band calls).

    fsizes: (n_levels, 4) level sizes as floats of the data dtype, then 0.5 and 1.0.
    """
    _trilinear_kernel(PackedLevels(data, offs, ws, hs), _Lookup(fsizes, fsizes[0, 2], fsizes[0, 3]),
                      sw, tw, lod, ok, out)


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
    sigma = check_sigma(sigma)
    s, t, J = check_coords(s, t, J)
    packed = packed_levels(texture, dtype)
    lod, ok = trilinear_lod(J, len(packed.widths), sigma)
    ok &= np.isfinite(s) & np.isfinite(t)
    sw = np.where(ok, wrap_unit(s), 0.0)
    tw = np.where(ok, wrap_unit(t), 0.0)
    return dtype, packed, lod, ok, sw, tw


def sample_trilinear(texture, s, t, J, *, sigma: float = 0.5, precision: str = "float64"):
    """Trilinear MIP lookup on ``texture.box_levels()``.

    Parameters
    ----------
    texture : fourtex.sampling.texture.Texture
    s, t : array_like (N,)
        Normalised texture coordinates, any real value (wrapped periodically).
    J : array_like (N, 2, 2)
        Footprint Jacobians in level-0 texels per pixel.
    sigma : float
        Pixel-filter standard deviation in pixels; scales the LOD (see module doc).
    precision : {"float64", "float32"}
        Kernel arithmetic.

    Returns
    -------
    ndarray (N, C) float64
        Rows with non-finite s, t or J are 0 (the footprint's ``valid`` is False).
    """
    dtype, packed, lod, ok, sw, tw = _prepare(texture, s, t, J, sigma, precision)
    sizes = np.stack([packed.widths, packed.heights], axis=1).astype(dtype)
    lk = _Lookup(sizes, dtype(0.5), dtype(1.0))
    out = np.zeros((sw.shape[0], packed.data.shape[1]), dtype=dtype)
    _trilinear_kernel(packed, lk, sw.astype(dtype), tw.astype(dtype), lod.astype(dtype), ok, out)
    return out.astype(np.float64)


def sample_point(texture, s, t, J, *, sigma: float = 0.5, precision: str = "float64",
                 mipmap: bool = False):
    """Nearest-texel lookup: level 0, or level ``round(lod)`` with ``mipmap=True``.

    Same arguments and return as :func:`sample_trilinear`; J and sigma matter only
    with ``mipmap=True`` (non-finite J still marks a row invalid, output 0).
    """
    dtype, packed, lod, ok, sw, tw = _prepare(texture, s, t, J, sigma, precision)
    level = np.rint(lod).astype(np.int64) if mipmap else np.zeros(sw.shape[0], np.int64)
    out = np.zeros((sw.shape[0], packed.data.shape[1]), dtype=dtype)
    _point_kernel(packed, sw, tw, level, ok, out)
    return out.astype(np.float64)


FILTERS.register("point", sample_point)
FILTERS.register("trilinear", sample_trilinear)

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

import numpy as np
from numba import njit

from fourtex._kernels.bilinear import bilerp_acc
from fourtex.sampling.filters.common import check_coords, check_precision, check_sigma, packed_levels
from fourtex.sampling.filters.registry import FILTERS
from fourtex.sampling.footprint import footprint, wrap_unit

__all__ = ["sample_trilinear", "sample_point", "trilinear_lod"]


def trilinear_lod(J, n_levels: int, sigma: float = 0.5):
    """LOD (N,) used by ``trilinear``/``point(mipmap=True)`` and validity mask (N,)."""
    fp = footprint(np.asarray(J, dtype=np.float64) * (2.0 * sigma), n_levels=n_levels)
    return fp.lod, fp.valid


@njit(cache=True)
def trilinear_kernel(data, offs, ws, hs, fsizes, sw, tw, lod, ok, out):
    """out[n] = lerp(bilerp(level L0), bilerp(level L0 + 1), frac(lod)).

    fsizes: (n_levels, 2) level sizes as floats of the data dtype; sw, tw wrapped
    normalised coordinates in [0, 1]; lod in [0, Lmax].
    """
    nl = ws.shape[0]
    C = data.shape[1]
    tmp = np.zeros(C, dtype=data.dtype)
    for n in range(sw.shape[0]):
        if not ok[n]:
            continue
        l = lod[n]
        fl = np.floor(l)
        L0 = int(fl)
        f = l - fl  # stays in the data dtype (l - L0 would promote to float64)
        if L0 >= nl - 1:
            L0 = nl - 1
            f = l - l
        L1 = L0 + 1
        if L1 > nl - 1:
            L1 = nl - 1
        for c in range(C):
            tmp[c] = 0
        wf = fsizes[L0, 0]
        hf = fsizes[L0, 1]
        bilerp_acc(data, offs[L0], ws[L0], hs[L0], wf, hf, sw[n] * wf - fsizes[0, 2],
                   tw[n] * hf - fsizes[0, 2], fsizes[0, 3] - f, tmp)
        if f > 0:
            wf = fsizes[L1, 0]
            hf = fsizes[L1, 1]
            bilerp_acc(data, offs[L1], ws[L1], hs[L1], wf, hf, sw[n] * wf - fsizes[0, 2],
                       tw[n] * hf - fsizes[0, 2], f, tmp)
        for c in range(C):
            out[n, c] = tmp[c]


@njit(cache=True)
def _point_kernel(data, offs, ws, hs, sw, tw, level, ok, out):
    for n in range(sw.shape[0]):
        if not ok[n]:
            continue
        L = level[n]
        w = ws[L]
        h = hs[L]
        ix = int(np.floor(sw[n] * w))  # texel i covers s in [i/w, (i+1)/w)
        iy = int(np.floor(tw[n] * h))
        if ix >= w:
            ix = w - 1
        if iy >= h:
            iy = h - 1
        r = offs[L] + iy * w + ix
        for c in range(data.shape[1]):
            out[n, c] = data[r, c]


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
    fsizes = np.zeros((len(packed.widths), 4), dtype=dtype)
    fsizes[:, 0] = packed.widths
    fsizes[:, 1] = packed.heights
    fsizes[:, 2] = 0.5
    fsizes[:, 3] = 1.0
    out = np.zeros((sw.shape[0], packed.data.shape[1]), dtype=dtype)
    trilinear_kernel(packed.data, packed.offsets, packed.widths, packed.heights, fsizes,
                      sw.astype(dtype), tw.astype(dtype), lod.astype(dtype), ok, out)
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
    _point_kernel(packed.data, packed.offsets, packed.widths, packed.heights, sw, tw,
                  level, ok, out)
    return out.astype(np.float64)


FILTERS.register("point", sample_point)
FILTERS.register("trilinear", sample_trilinear)

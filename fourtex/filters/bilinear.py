"""Periodic bilinear lookups on one pyramid level, shared by every CPU sampler.

Conventions (SPEC §1/§4): level-L texel ``i`` has its centre at ``s = (i + 0.5)/W_L``,
so a lookup at ``s`` reads the continuous texel coordinate ``x = s * W_L - 0.5`` and
blends texels ``floor(x)`` and ``floor(x) + 1`` (mod ``W_L``); likewise in y with
``t`` going *down* the image (row 0 at ``t = 0.5/H``), as OpenImageIO does.

Pyramids are handed to the numba kernels packed into one contiguous array
(:class:`PackedLevels`): level ``L`` occupies rows ``offsets[L] : offsets[L+1]``
of ``data`` in row-major texel order. Packing is cached on the texture per dtype.

Functions
---------
bilinear_lookup(level, s, t, precision=...) : vectorised lookups on one level.
sample_bilinear(texture, s, t, J, ...)      : the ``bilinear`` filter (level 0,
                                              footprint ignored).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex.footprint import wrap_unit

__all__ = ["PackedLevels", "pack_levels", "packed_levels", "bilinear_lookup",
           "sample_bilinear", "check_precision", "check_coords", "bilerp_acc", "tap4"]

_PRECISIONS = {"float64": np.float64, "float32": np.float32}


class PackedLevels(NamedTuple):
    """A pyramid flattened for numba kernels.

    data : (P, C) float32/float64, all levels' texels, row-major per level.
    offsets : (n_levels + 1,) int64, first row of each level in ``data``.
    widths, heights : (n_levels,) int64, level sizes.
    """

    data: np.ndarray
    offsets: np.ndarray
    widths: np.ndarray
    heights: np.ndarray


def check_precision(precision) -> type:
    """The numpy dtype for ``precision`` ("float64" or "float32"), else ValueError."""
    try:
        return _PRECISIONS[precision]
    except (KeyError, TypeError):
        raise ValueError(f"precision must be 'float64' or 'float32', got {precision!r}") from None


def check_coords(s, t, J=None):
    """Validate s, t (N,) and optionally J (N, 2, 2); return float64 arrays."""
    s = np.asarray(s, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if s.ndim != 1 or t.shape != s.shape:
        raise ValueError(f"s and t must be 1-D arrays of equal length, got {s.shape} and {t.shape}")
    if J is None:
        return s, t
    J = np.asarray(J, dtype=np.float64)
    if J.shape != (s.shape[0], 2, 2):
        raise ValueError(f"J must have shape ({s.shape[0]}, 2, 2), got {J.shape}")
    return s, t, J


def pack_levels(levels, dtype=np.float64) -> PackedLevels:
    """Flatten a list of (H_L, W_L, C) levels into a :class:`PackedLevels`."""
    if not levels:
        raise ValueError("pack_levels needs at least one level")
    C = levels[0].shape[2]
    sizes = [lv.shape[0] * lv.shape[1] for lv in levels]
    offsets = np.zeros(len(levels) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum(sizes)
    data = np.empty((int(offsets[-1]), C), dtype=dtype)
    for L, lv in enumerate(levels):
        if lv.ndim != 3 or lv.shape[2] != C:
            raise ValueError(f"level {L} has shape {lv.shape}, expected (h, w, {C})")
        data[offsets[L]:offsets[L + 1]] = lv.reshape(-1, C)
    widths = np.array([lv.shape[1] for lv in levels], dtype=np.int64)
    heights = np.array([lv.shape[0] for lv in levels], dtype=np.int64)
    return PackedLevels(data, offsets, widths, heights)


def packed_levels(texture, dtype=np.float64) -> PackedLevels:
    """The texture's box pyramid packed in ``dtype``, cached on the texture object."""
    cache = texture.__dict__.setdefault("_fourtex_packed_box", {})
    key = np.dtype(dtype).str
    levels = texture.box_levels()
    hit = cache.get(key)
    if hit is None or hit[0] is not levels:
        hit = (levels, pack_levels(levels, dtype))
        cache[key] = hit
    return hit[1]


@njit(cache=True, inline="always")
def bilerp_acc(data, off, w, h, wf, hf, x, y, wt, acc):
    """``acc += wt * bilinear(level, x, y)`` at continuous texel coords (any finite x, y).

    ``data[off:off + w*h]`` is the level (``w``, ``h`` ints; ``wf``, ``hf`` the same
    sizes as floats of the data dtype, so float32 arithmetic stays float32); texel
    centres are at integer (x, y); both axes wrap periodically.
    """
    x = x - np.floor(x / wf) * wf
    y = y - np.floor(y / hf) * hf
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
    r0 = off + iy * w
    r1 = off + iy1 * w
    for c in range(data.shape[1]):
        t00 = data[r0 + ix, c]
        t01 = data[r0 + ix1, c]
        t10 = data[r1 + ix, c]
        t11 = data[r1 + ix1, c]
        top = t00 + fx * (t01 - t00)
        bot = t10 + fx * (t11 - t10)
        acc[c] += wt * (top + fy * (bot - top))


@njit(cache=True, inline="always")
def tap4(data, off, wL, hL, ix0, iy0, qx, qy, wt):
    """``wt * bilinear(level, ix0 + qx, iy0 + qy)`` as four channel values.

    The level is ``data[off:off + wL*hL]``; ``(ix0, iy0)`` an integer texel (any
    int64; wrapped), ``(qx, qy)`` an offset from it (finite, ``|q| < 2**62``) in the
    data dtype. Keeping the position as integer + small offset preserves float32
    accuracy on big levels. Both axes wrap; channels beyond ``data.shape[1]`` are 0.
    """
    fx = np.floor(qx)
    fy = np.floor(qy)
    tx = qx - fx
    ty = qy - fy
    jx = ix0 + int(fx)
    jy = iy0 + int(fy)
    if jx < 0 or jx >= wL:
        jx %= wL
    if jy < 0 or jy >= hL:
        jy %= hL
    jx1 = jx + 1 if jx + 1 < wL else 0
    jy1 = jy + 1 if jy + 1 < hL else 0
    wy1 = wt * ty
    wy0 = wt - wy1
    w01 = wy0 * tx
    w00 = wy0 - w01
    w11 = wy1 * tx
    w10 = wy1 - w11
    b00 = off + jy * wL + jx
    b01 = off + jy * wL + jx1
    b10 = off + jy1 * wL + jx
    b11 = off + jy1 * wL + jx1
    C = data.shape[1]
    z = wt - wt
    v0 = w00 * data[b00, 0] + w01 * data[b01, 0] + w10 * data[b10, 0] + w11 * data[b11, 0]
    v1 = v2 = v3 = z
    if C > 1:
        v1 = w00 * data[b00, 1] + w01 * data[b01, 1] + w10 * data[b10, 1] + w11 * data[b11, 1]
        if C > 2:
            v2 = (w00 * data[b00, 2] + w01 * data[b01, 2] + w10 * data[b10, 2]
                  + w11 * data[b11, 2])
            if C > 3:
                v3 = (w00 * data[b00, 3] + w01 * data[b01, 3] + w10 * data[b10, 3]
                      + w11 * data[b11, 3])
    return v0, v1, v2, v3


@njit(cache=True)
def _bilinear_kernel(data, off, w, h, sizes, x, y, ok, out):
    # sizes = [w, h, 1] in the data dtype
    for n in range(x.shape[0]):
        if ok[n]:
            bilerp_acc(data, off, w, h, sizes[0], sizes[1], x[n], y[n], sizes[2], out[n])


def bilinear_lookup(level, s, t, *, precision: str = "float64") -> np.ndarray:
    """Bilinear, periodically wrapped lookups on one level.

    Parameters
    ----------
    level : ndarray (h, w, C)
        One pyramid level (or any image).
    s, t : array_like (N,)
        Normalised coordinates (any real value; wrapped). Non-finite rows give 0.
    precision : {"float64", "float32"}
        Arithmetic dtype of the kernel.

    Returns
    -------
    ndarray (N, C) float64
    """
    dtype = check_precision(precision)
    s, t = check_coords(s, t)
    level = np.asarray(level, dtype=np.float64)
    if level.ndim == 2:
        level = level[:, :, None]
    h, w, C = level.shape
    ok = np.isfinite(s) & np.isfinite(t)
    x = np.where(ok, wrap_unit(s), 0.0) * w - 0.5
    y = np.where(ok, wrap_unit(t), 0.0) * h - 0.5
    data = np.ascontiguousarray(level.reshape(-1, C), dtype=dtype)
    out = np.zeros((s.shape[0], C), dtype=dtype)
    sizes = np.array([w, h, 1], dtype=dtype)
    _bilinear_kernel(data, 0, w, h, sizes, x.astype(dtype), y.astype(dtype), ok, out)
    return out.astype(np.float64)


def sample_bilinear(texture, s, t, J, *, sigma: float = 0.5, precision: str = "float64"):
    """``bilinear`` filter: one bilinear lookup on level 0; J and sigma are ignored.

    Returns (N, C) float64; rows with non-finite s, t or J are 0.
    """
    s, t, J = check_coords(s, t, J)
    out = bilinear_lookup(texture.pixels, s, t, precision=precision)
    out[~np.isfinite(J).all(axis=(1, 2))] = 0.0
    return out

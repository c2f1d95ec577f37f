"""Periodic bilinear lookups on one pyramid level, shared by every CPU sampler.

Conventions (docs/design.md §1, §4): level-L texel ``i`` has its centre at ``s = (i + 0.5)/W_L``,
so a lookup at ``s`` reads the continuous texel coordinate ``x = s * W_L - 0.5`` and
blends texels ``floor(x)`` and ``floor(x) + 1`` (mod ``W_L``); likewise in y with
``t`` going *down* the image (row 0 at ``t = 0.5/H``), as OpenImageIO does.

Functions
---------
bilinear_lookup(level, s, t, precision=...) : vectorised lookups on one level.
BILINEAR                                    : the ``bilinear`` filter's record (level 0,
                                              footprint ignored).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fourtex._kernels.bilinear import bilerp_acc
from fourtex.sampling.filters.common import check_coords, check_precision
from fourtex.sampling.filters.contract import Contract, Filter, NoOptions
from fourtex.sampling.filters.registry import FILTERS
from fourtex.sampling.footprint import wrap_unit

__all__ = ["bilinear_lookup", "BILINEAR"]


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


def _run(texture, s, t, J, opts: NoOptions, *, sigma: float, precision: str) -> np.ndarray:
    """``bilinear`` filter: one bilinear lookup on level 0; J (beyond its validity) and sigma are ignored."""
    out = bilinear_lookup(texture.pixels, s, t, precision=precision)
    out[~np.isfinite(J).all(axis=(1, 2))] = 0.0
    return out


BILINEAR = FILTERS.register("bilinear", Filter(
    "bilinear", _run, summary="one bilinear lookup on level 0 (the footprint is ignored)",
    contract=Contract(convex=True, wide="ignored", centre="bilinear")))

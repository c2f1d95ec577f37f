"""The continuous normal field SBM learns from: the bilinear reconstruction sampled at sub-texel positions.

The shade-averaging reference (and every method at magnification) sees the renormalised
bilinear interpolation of the level-0 normals, not the texel-centre normals alone. A
block's groups should summarise *that* distribution: the field over the block's area.
:func:`bilinear_field` samples it on a ``P x P`` lattice per texel, at the centres of
equal sub-cells, so every sample carries the same area weight ``1 / P^2`` texel and the
plain (unweighted) SBM learning and grouping of :mod:`fourtex.bump.sbm` run on it as on
a map ``P`` times larger (block ``i`` of a level covers the same area of the surface).

Texel ``c``'s centre is at ``u = c`` (the shader's convention, ``u = s W - 0.5``); its
sub-cell ``j`` is centred at ``u = c - 0.5 + (j + 0.5) / P``. The map tiles (indices wrap).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

__all__ = ["MAX_FIELD_VECTORS", "bilinear_field", "field_subsamples"]

#: Most vectors the sampled field may hold (2^22: 96 MiB of float64 normals); larger maps
#: use a smaller power-of-two P (a 1024^2 map: P = 2; 2048^2 and larger: P = 1).
MAX_FIELD_VECTORS = 1 << 22


def field_subsamples(width: int, height: int, requested: int) -> int:
    """The sub-samples per texel axis used for a ``width x height`` map: ``requested``,
    halved until ``P^2 W H <= MAX_FIELD_VECTORS`` (at least 1)."""
    p = int(requested)
    while p > 1 and p * p * width * height > MAX_FIELD_VECTORS:
        p //= 2
    return max(p, 1)


def bilinear_field(normals: np.ndarray, subsamples: int) -> np.ndarray:
    """The renormalised bilinear field of a periodic normal map on ``P x P`` sub-cells per texel.

    Parameters
    ----------
    normals : ndarray (H, W, 3)
        Unit level-0 normals.
    subsamples : int
        ``P >= 1`` per axis (1 returns the normals themselves).

    Returns
    -------
    ndarray (P H, P W, 3) float64
        Row ``P r + i``, column ``P c + j``: the field at ``(u, v) = (c - 0.5 + (j + 0.5) / P,
        r - 0.5 + (i + 0.5) / P)``, unit length (a vanishing interpolant gives (0, 0, 1);
        between four equal texels exactly their normal).
    """
    n = np.asarray(normals, dtype=np.float64)
    if n.ndim != 3 or n.shape[2] != 3 or n.shape[0] < 1 or n.shape[1] < 1:
        raise ValueError(f"normals must have shape (H, W, 3), got {n.shape}")
    P = int(subsamples)
    if P < 1:
        raise ValueError(f"subsamples must be >= 1, got {subsamples!r}")
    if P == 1:
        return n.copy()
    H, W = n.shape[:2]
    n = np.ascontiguousarray(n)
    off = (np.arange(P) + 0.5) / P - 0.5           # sub-cell centres relative to the texel centre

    def axis(size):
        u = (np.arange(size)[:, None] + off[None, :]).ravel()
        i0 = np.floor(u).astype(np.int64)
        f = u - i0
        return i0 % size, (i0 + 1) % size, f

    y0, y1, fy = axis(H)
    x0, x1, fx = axis(W)
    out = np.empty((P * H, P * W, 3))
    _field_kernel(n, y0, y1, fy, x0, x1, fx, out)
    return out


@njit(cache=True, parallel=True)
def _field_kernel(n, y0, y1, fy, x0, x1, fx, out):
    """The field's rows in parallel: per sub-cell the same float operations, in the same
    order, as numpy's ``(n00 (1 - fx) + n01 fx) (1 - fy) + (n10 (1 - fx) + n11 fx) fy``,
    renormalised (a vanishing interpolant gives (0, 0, 1)); where the four texels are one
    normal, exactly that normal (flat regions keep Q = 0 exactly)."""
    for r in prange(out.shape[0]):
        a, b, wy = y0[r], y1[r], fy[r]
        for c in range(out.shape[1]):
            p, q, wx = x0[c], x1[c], fx[c]
            same = True
            for d in range(3):
                v00, v01, v10, v11 = n[a, p, d], n[a, q, d], n[b, p, d], n[b, q, d]
                if not (v00 == v01 and v00 == v10 and v00 == v11):
                    same = False
                out[r, c, d] = (v00 * (1 - wx) + v01 * wx) * (1 - wy) + (v10 * (1 - wx) + v11 * wx) * wy
            if same:
                for d in range(3):
                    out[r, c, d] = n[a, p, d]
                continue
            ln = math.sqrt(out[r, c, 0] * out[r, c, 0] + out[r, c, 1] * out[r, c, 1] + out[r, c, 2] * out[r, c, 2])
            if ln > 0.0:
                for d in range(3):
                    out[r, c, d] = out[r, c, d] / ln
            else:
                out[r, c, 0] = 0.0
                out[r, c, 1] = 0.0
                out[r, c, 2] = 1.0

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

import numpy as np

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
    off = (np.arange(P) + 0.5) / P - 0.5           # sub-cell centres relative to the texel centre

    def axis(size):
        u = (np.arange(size)[:, None] + off[None, :]).ravel()
        i0 = np.floor(u).astype(np.int64)
        f = u - i0
        return i0 % size, (i0 + 1) % size, f

    y0, y1, fy = axis(H)
    x0, x1, fx = axis(W)
    fx = fx[None, :, None]
    fy = fy[:, None, None]
    n00, n01 = n[y0][:, x0], n[y0][:, x1]
    n10, n11 = n[y1][:, x0], n[y1][:, x1]
    f = (n00 * (1 - fx) + n01 * fx) * (1 - fy) + (n10 * (1 - fx) + n11 * fx) * fy
    ln = np.linalg.norm(f, axis=2, keepdims=True)
    out = f / np.where(ln > 0, ln, 1.0)
    out[ln[..., 0] == 0.0] = (0.0, 0.0, 1.0)
    # Where the four texels are one normal the field is that normal exactly (not its
    # renormalised rounding): flat regions keep Q = 0 exactly.
    same = np.all((n00 == n01) & (n00 == n10) & (n00 == n11), axis=2)
    out[same] = n00[same]
    return out

"""Pixel footprints: closed-form SVD of the texture Jacobian, LOD, sector (docs/design.md §6).

Every filter starts here. A pixel's footprint is the Jacobian
``J = d(u, v)/d(X, Y)`` in level-0 texels per screen pixel, shape (N, 2, 2),
``J[n] = [[du/dX, du/dY], [dv/dX, dv/dY]]`` (u right, v down the image, X right,
Y down the screen). Its singular values ``l1 >= l2`` are the major/minor axis
lengths, its left singular vectors ``e1, e2`` the texture-space axis directions and
its right singular vectors ``v1, v2`` the screen-space directions that map onto
them: ``J @ v1 = l1 * e1``, ``J @ v2 = l2 * e2``.

The 2x2 SVD is closed form (Blinn's rotation/reflection split) and stays accurate
for entries from 1e-12 to 1e12, rank-1, zero and mirrored (det < 0) Jacobians: the
matrix is first scaled by an exact power of two, and the minor axis comes from the
determinant (computed with an error-free product) divided by the major axis, so it
keeps its relative accuracy even when ``l2 << l1``.

The module also holds the periodic coordinate wrap every sampler uses
(:func:`wrap_unit`, :func:`texel_coords`), exact for coordinates like ``s + 1e6``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex._kernels.linalg import svd2

__all__ = ["Footprint", "footprint", "footprint_row", "svd2", "wrap_unit", "texel_coords", "bounded_columns",
           "MIN_AXIS"]

#: Smallest axis length in level-0 texels (docs/design.md §6): zero or tiny axes clamp to it.
MIN_AXIS = 1e-6

@dataclass(frozen=True)
class Footprint:
    """Per-pixel footprint geometry; every array has N rows.

    Attributes
    ----------
    l1, l2 : ndarray (N,) float64
        Major / minor axis lengths in level-0 texels per pixel, ``l1 >= l2 >= 1e-6``.
        ``l2`` is already widened to ``l1 / max_anisotropy`` when that was given.
    e1, e2 : ndarray (N, 2) float64
        Unit texture-space directions ``(du, dv)`` of the major / minor axis.
    v1, v2 : ndarray (N, 2) float64
        Unit screen-space directions ``(dX, dY)`` with ``J v1 = l1 e1``,
        ``J v2 = l2_raw e2`` (``l2_raw`` the unclamped minor axis).
    theta : ndarray (N,) float64
        Angle of ``e1`` in degrees, ``atan2(e1_v, e1_u)`` folded into ``[0, 180)``
        (v points down the image, so angles turn clockwise on screen).
    lod : ndarray (N,) float64
        ``clamp(log2(l1), 0, n_levels - 1)``.
    sub : ndarray (N,) float64
        ``clamp(log2(l2), 0, floor(lod))``.
    sector : ndarray (N,) int64
        Angle sector in ``0 .. n_angles-1``: sector ``a`` is centred on
        ``a * 180 / n_angles`` degrees and spans the half-open interval
        ``[centre - w/2, centre + w/2)``, ``w = 180 / n_angles`` (a boundary angle
        belongs to the sector above it; sector 0 wraps around 0/180).
    valid : ndarray (N,) bool
        False where J (or s, t when given) is not finite. Invalid rows hold the
        footprint of the identity Jacobian so downstream arithmetic stays finite.
    n_levels, n_angles : int
        The parameters used.
    """

    l1: np.ndarray
    l2: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    v1: np.ndarray
    v2: np.ndarray
    theta: np.ndarray
    lod: np.ndarray
    sub: np.ndarray
    sector: np.ndarray
    valid: np.ndarray
    n_levels: int
    n_angles: int

    def __len__(self) -> int:
        return self.l1.shape[0]

    @property
    def anisotropy(self) -> np.ndarray:
        """``l1 / l2`` (N,), at least 1."""
        return self.l1 / self.l2


def as_jacobian(J) -> np.ndarray:
    """Validate and return J as a float64 array of shape (N, 2, 2)."""
    J = np.asarray(J, dtype=np.float64)
    if J.ndim != 3 or J.shape[1:] != (2, 2):
        raise ValueError(f"J must have shape (N, 2, 2), got {J.shape}")
    return J


@njit(cache=True, inline="always")
def footprint_row(a, b, c, d, lmax, n_angles, max_aniso):
    """The footprint of one finite Jacobian ``[[a, b], [c, d]]`` (see :func:`footprint`).

    Returns ``(l1, l2, ex, ey, vx, vy, sgn, theta, sector, lod, sub)``: the clamped
    axes, ``e1``, ``v1``, the determinant's sign, the angle in degrees, the sector,
    LOD and sub-level; ``max_aniso`` 0 for none. One step shared by
    :func:`footprint` and the kernels that fuse their own set-up (``fourier``).
    """
    l1, l2, ex, ey, vx, vy, sgn = svd2(a, b, c, d)
    l1 = max(l1, MIN_AXIS)
    l2 = max(l2, MIN_AXIS)
    if max_aniso > 0.0:
        l2 = max(l2, l1 / max_aniso)
    width = 180.0 / n_angles
    th_deg = math.degrees(math.atan2(ey, ex)) % 180.0
    if th_deg >= 180.0:  # -tiny % 180 rounds to 180
        th_deg = 0.0
    sector = int(math.floor((th_deg + 0.5 * width) / width)) % n_angles
    lo = min(max(math.log2(l1), 0.0), lmax)
    sub = min(max(math.log2(l2), 0.0), math.floor(lo))
    return l1, l2, ex, ey, vx, vy, sgn, th_deg, sector, lo, sub


class _FootprintArrays(NamedTuple):
    """The (N,) / (N, 2) outputs :func:`_footprint_kernel` fills (the fields of :class:`Footprint`)."""

    l1: np.ndarray
    l2: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    v1: np.ndarray
    v2: np.ndarray
    theta: np.ndarray
    lod: np.ndarray
    sub: np.ndarray
    sector: np.ndarray
    valid: np.ndarray


@njit(cache=True)
def _footprint_kernel(J, st, use_st, lmax, n_angles, max_aniso, out):
    """Fill the :class:`_FootprintArrays` ``out`` row by row with :func:`footprint_row` (not
    ``parallel``: a parfor's writes into NamedTuple-held arrays are lost, docs/choices.md,
    "Kernel arguments: NamedTuples at the entry, plain arrays in the steps (issue 8)")."""
    l1o, l2o, e1, e2, v1, v2 = out.l1, out.l2, out.e1, out.e2, out.v1, out.v2
    theta, lod, sub, sector, valid = out.theta, out.lod, out.sub, out.sector, out.valid
    for n in range(J.shape[0]):
        a, b, c, d = J[n, 0, 0], J[n, 0, 1], J[n, 1, 0], J[n, 1, 1]
        ok = (np.isfinite(a) and np.isfinite(b) and np.isfinite(c) and np.isfinite(d))
        if use_st:
            ok = ok and np.isfinite(st[n, 0]) and np.isfinite(st[n, 1])
        valid[n] = ok
        if not ok:  # footprint of the identity keeps downstream arithmetic finite
            a, b, c, d = 1.0, 0.0, 0.0, 1.0
        l1, l2, ex, ey, vx, vy, sgn, th, sec, lo, sb = footprint_row(a, b, c, d, lmax, n_angles, max_aniso)
        l1o[n] = l1
        l2o[n] = l2
        e1[n, 0], e1[n, 1] = ex, ey
        e2[n, 0], e2[n, 1] = -ey, ex
        v1[n, 0], v1[n, 1] = vx, vy
        v2[n, 0], v2[n, 1] = -sgn * vy, sgn * vx
        theta[n] = th
        sector[n] = sec
        lod[n] = lo
        sub[n] = sb


def footprint(J, *, n_levels: int, n_angles: int = 4, max_anisotropy: float | None = None,
              s=None, t=None) -> Footprint:
    """Major/minor axes, directions, LOD, sub-level and sector of each footprint.

    Parameters
    ----------
    J : array_like, shape (N, 2, 2)
        Jacobians ``d(u, v)/d(X, Y)`` in level-0 texels per pixel.
    n_levels : int
        Number of MIP levels (``Lmax + 1``); LOD is clamped to ``[0, n_levels - 1]``.
    n_angles : int, optional
        Number of angle sectors A (default 4: centred on 0, 45, 90, 135 degrees).
    max_anisotropy : float, optional
        If given (>= 1), the minor axis is widened to at least ``l1 / max_anisotropy``
        (blur rather than alias); ``sub`` uses the widened axis.
    s, t : array_like (N,), optional
        Texture coordinates; non-finite ones also mark the row invalid.

    Returns
    -------
    Footprint
    """
    J = as_jacobian(J)
    if int(n_levels) != n_levels or n_levels < 1:
        raise ValueError(f"n_levels must be a positive integer, got {n_levels!r}")
    if int(n_angles) != n_angles or n_angles < 1:
        raise ValueError(f"n_angles must be a positive integer, got {n_angles!r}")
    if max_anisotropy is not None and not (max_anisotropy >= 1.0):
        raise ValueError(f"max_anisotropy must be >= 1, got {max_anisotropy!r}")
    N = J.shape[0]
    use_st = s is not None or t is not None
    st = np.zeros((N if use_st else 0, 2))
    for k, (name, x) in enumerate((("s", s), ("t", t))):
        if x is not None:
            x = np.asarray(x, dtype=np.float64)
            if x.shape != (N,):
                raise ValueError(f"{name} must have shape ({N},), got {x.shape}")
            st[:, k] = x
    one, two = (lambda: np.empty(N)), (lambda: np.empty((N, 2)))
    out = _FootprintArrays(one(), one(), two(), two(), two(), two(), one(), one(), one(),
                           np.empty(N, dtype=np.int64), np.empty(N, dtype=np.bool_))
    _footprint_kernel(np.ascontiguousarray(J), st, use_st, float(n_levels - 1), int(n_angles),
                      float(max_anisotropy or 0.0), out)
    return Footprint(**out._asdict(), n_levels=int(n_levels), n_angles=int(n_angles))


def bounded_columns(J, limit: float, *, return_scale: bool = False):
    """J (N, 2, 2) float64 with every column scaled by a power of two so its entries are at most ``limit``.

    A column ``(dU/dX, dV/dX)`` (or ``d/dY``) whose largest entry exceeds ``limit`` is
    multiplied by ``2^-e``, the smallest such power: exact, and it keeps the column's
    direction, so ``J^T omega`` stays zero where it was zero (a footprint of ``1e39``
    texels along ``(1, 2)`` still passes the frequencies orthogonal to it) and stays
    beyond any Gaussian response elsewhere. Clipping each entry instead would turn
    ``(1e39, 2e39)`` into ``(limit, limit)``: another direction. Other columns, and
    non-finite ones, are returned unchanged.

    With ``return_scale`` also the (N, 2) float64 factors ``2^e`` (1 for unscaled
    columns): ``J[:, :, j] == bounded[:, :, j] * scale[:, j]``, so a caller can undo the
    scaling after a product (``(J^T omega)_j = (bounded^T omega)_j * scale_j``, exact
    until it overflows to the infinity it should be). Without that, a column's small
    entry is scaled with its huge one: ``(4, 1e308)`` against ``omega = (w, 0)`` gives
    ``4 w / 16`` instead of ``4 w``.
    """
    J = np.array(J, dtype=np.float64)
    big = np.abs(J).max(axis=-2)  # (N, 2): the largest entry of each column
    over = np.isfinite(big) & (big > limit)
    scale = np.ones(big.shape)
    if over.any():
        _, e = np.frexp(big[over] / limit)  # big / limit = m 2^e, m in [0.5, 1)
        n, j = np.nonzero(over)
        J[n, :, j] = np.ldexp(J[n, :, j], -e[:, None])
        scale[n, j] = np.ldexp(1.0, e)
    return (J, scale) if return_scale else J


def wrap_unit(x) -> np.ndarray:
    """``x - floor(x)``: periodic wrap of normalised coordinates into ``[0, 1]``.

    The subtraction is exact in float64, so ``wrap_unit(s + 1e6)`` equals
    ``wrap_unit(s)`` bit for bit whenever ``s + 1e6`` is itself exact. The result
    can be exactly 1.0 for tiny negative inputs; :func:`texel_coords` handles that.
    Non-finite inputs give NaN.
    """
    x = np.asarray(x, dtype=np.float64)
    with np.errstate(invalid="ignore"):  # inf - inf: NaN is the documented answer
        return x - np.floor(x)


def texel_coords(s, t, width: int, height: int):
    """Wrapped continuous texel coordinates of (s, t) on a ``width x height`` level.

    Texel ``i`` has its centre at ``s = (i + 0.5) / width`` (docs/design.md §1, §4), so the
    returned ``x = s * width - 0.5`` wrapped into ``[0, width)`` (likewise y):
    texel centres sit at integers and bilinear taps are ``floor(x)`` and
    ``floor(x) + 1 (mod width)``.

    Parameters
    ----------
    s, t : array_like (N,)
        Normalised coordinates, any finite real value.
    width, height : int
        Level size in texels.

    Returns
    -------
    x, y : ndarray (N,) float64 in ``[0, width)`` and ``[0, height)``.
    """
    out = []
    for q, n in ((s, width), (t, height)):
        x = wrap_unit(q) * n - 0.5
        with np.errstate(invalid="ignore"):
            x = np.where(x < 0.0, x + n, x)
            x = np.where(x >= n, x - n, x)  # rounding can land exactly on n
        out.append(x)
    return out[0], out[1]

"""Bounds on what an environment map shows inside a cone of directions: the max and min mips the
converged bump reference uses to find highlights it may have missed.

A reference sample reads the level-0 environment bilinearly along one reflected
direction. Every direction within ``rho`` radians of an axis ``r`` lies in a
latitude-longitude box around ``r``; the largest level-0 texel (max channel) inside the
box bounds every bilinear reading there from above, the smallest (min channel) from
below. :func:`max_mip` reduces level 0 by 2 x 2 maxima and minima so that the box is
read on the finest level where it spans at most CAP_BLOCKS + 1 texels per axis. The cones
come from the normal map: the renormalised bilinear normals
of one texel cell are positive combinations of its corner normals, so they lie in the
cone of those; reflection at most doubles its angle (:func:`piece_cap`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex._kernels.frames import to_world
from fourtex.bump.shading import _bilinear_normal

__all__ = ["MaxMip", "CAP_BLOCKS", "max_mip", "placeholder_mip", "pack_mip", "cone_bound", "cone_bounds",
           "cap_bounds", "node_bounds"]

#: The cone's lat-long box is read on the finest max-mip level where it spans at most
#: CAP_BLOCKS + 1 texels per axis.
CAP_BLOCKS = 4


class MaxMip(NamedTuple):
    """The max and min mips of an environment's level 0, packed.

    Attributes
    ----------
    data : ndarray (P,) float64
        The maxima over channels, every level row-major, level after level (the last is
        1 x 1: the map's maximum).
    offsets, widths, heights : ndarray (levels,) int64
        First texel of each level in ``data``, and its size.
    low : ndarray (P,) float64
        The minima over channels, laid out as ``data``.
    """

    data: np.ndarray
    offsets: np.ndarray
    widths: np.ndarray
    heights: np.ndarray
    low: np.ndarray


def _reduce(lv, op):
    """``lv`` and its 2 x 2 reductions by ``op`` (x wraps, odd sizes repeat their last row /
    first column) down to 1 x 1."""
    levels = [lv]
    while lv.shape[0] > 1 or lv.shape[1] > 1:
        if lv.shape[1] % 2:
            lv = np.concatenate([lv, lv[:, :1]], axis=1) if lv.shape[1] > 1 else lv
        if lv.shape[0] % 2:
            lv = np.concatenate([lv, lv[-1:]], axis=0) if lv.shape[0] > 1 else lv
        hh, ww = lv.shape
        lv = op(lv.reshape(max(hh // 2, 1), min(hh, 2), max(ww // 2, 1), min(ww, 2)), axis=(1, 3))
        levels.append(lv)
    return levels


def max_mip(env) -> MaxMip:
    """Levels of the environment's level-0 radiance reduced by 2 x 2 maxima (of the max
    channel) and minima (of the min channel) down to 1 x 1: what bounds the radiance
    read inside a cone from above and below."""
    top = _reduce(np.asarray(env.level(0)).max(axis=2), np.max)
    low = _reduce(np.asarray(env.level(0)).min(axis=2), np.min)
    offs = np.cumsum([0] + [x.size for x in top[:-1]]).astype(np.int64)
    return MaxMip(np.concatenate([x.ravel() for x in top]), offs,
                  np.array([x.shape[1] for x in top], np.int64), np.array([x.shape[0] for x in top], np.int64),
                  np.concatenate([x.ravel() for x in low]))


def placeholder_mip() -> MaxMip:
    """A 1 x 1 mip of 0 (Phong shading has no environment, hence no bound to test)."""
    z = np.zeros(1, np.int64)
    return MaxMip(np.zeros(1), z, z + 1, z + 1, np.zeros(1))


def pack_mip(mip: MaxMip) -> tuple[np.ndarray, np.ndarray]:
    """The mips as the kernels read them: ``(values (2, P): maxima, minima; sizes (3, levels):
    offsets, widths, heights)`` (two arrays, so that steps take them loose)."""
    return (np.ascontiguousarray(np.stack([mip.data, mip.low])),
            np.ascontiguousarray(np.stack([mip.offsets, mip.widths, mip.heights])))


@njit(cache=True)
def _block_bounds(values, sizes, a, b, ylo, yhi, j):
    """Min and max of level ``j`` of the mips (`pack_mip`) over level-0 columns a..b
    (0 <= a <= b < W0) and rows ylo..yhi."""
    off = sizes[0, j]
    w = sizes[1, j]
    top = 0.0
    low = np.inf
    for yb in range(ylo >> j, (yhi >> j) + 1):
        for xb in range(a >> j, (b >> j) + 1):
            top = max(top, values[0, off + yb * w + xb])
            low = min(low, values[1, off + yb * w + xb])
    return low, top


@njit(cache=True)
def cap_bounds(values, sizes, rx, ry, rz, rho):
    """Lower and upper bounds ``(low, top)`` on the level-0 environment (min and max channel)
    read bilinearly along any direction within ``rho`` radians of ``r`` (the lat-long box of
    the cap, on the mips ``values, sizes`` of `pack_mip`)."""
    w0 = sizes[1, 0]
    h0 = sizes[2, 0]
    top_level = sizes.shape[1] - 1
    rn = math.sqrt(rx * rx + ry * ry + rz * rz)
    if not rho < 0.5 * math.pi or rn == 0.0:
        return values[1, sizes[0, top_level]], values[0, sizes[0, top_level]]
    theta = math.acos(min(max(ry / rn, -1.0), 1.0))
    phi = math.atan2(rx, -rz)
    y0 = min(max(int(math.floor((theta - rho) / math.pi * h0 - 0.5)), 0), h0 - 1)
    y1 = min(max(int(math.floor((theta + rho) / math.pi * h0 - 0.5)) + 1, 0), h0 - 1)
    if theta - rho <= 0.0 or theta + rho >= math.pi:
        x0, x1 = 0, w0 - 1
    else:
        dphi = math.asin(min(1.0, math.sin(rho) / math.sin(theta)))
        x0 = int(math.floor(((phi - dphi) / (2.0 * math.pi) + 0.5) * w0 - 0.5))
        x1 = int(math.floor(((phi + dphi) / (2.0 * math.pi) + 0.5) * w0 - 0.5)) + 1
        if x1 - x0 + 1 >= w0:
            x0, x1 = 0, w0 - 1
    j = 0
    while j < top_level and (((x1 - x0) >> j) > CAP_BLOCKS or ((y1 - y0) >> j) > CAP_BLOCKS):
        j += 1
    a = x0 % w0
    b = x1 % w0
    if x0 >= 0 and x1 < w0:
        return _block_bounds(values, sizes, x0, x1, y0, y1, j)
    if a <= b and x1 - x0 + 1 < w0:   # the whole interval wrapped by one period
        return _block_bounds(values, sizes, a, b, y0, y1, j)
    lo1, hi1 = _block_bounds(values, sizes, a, w0 - 1, y0, y1, j)
    lo2, hi2 = _block_bounds(values, sizes, 0, b, y0, y1, j)
    return min(lo1, lo2), max(hi1, hi2)


@njit(cache=True)
def _cap_many(values, sizes, d, rho, low, top):
    for n in range(d.shape[0]):
        low[n], top[n] = cap_bounds(values, sizes, d[n, 0], d[n, 1], d[n, 2], rho[n])


def cone_bounds(env, directions, rho) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds (N,) each on the level-0 radiance (min and max channel,
    bilinear) the environment shows along any direction within ``rho`` radians of
    ``directions (N, 3)`` (the bounds the tiled reference tests its nodes with)."""
    d = np.ascontiguousarray(np.asarray(directions, dtype=np.float64).reshape(-1, 3))
    r = np.ascontiguousarray(np.broadcast_to(np.asarray(rho, dtype=np.float64), (d.shape[0],)))
    low, top = np.empty(d.shape[0]), np.empty(d.shape[0])
    _cap_many(*pack_mip(max_mip(env)), d, r, low, top)
    return low, top


def cone_bound(env, directions, rho) -> np.ndarray:
    """The upper bounds of :func:`cone_bounds`."""
    return cone_bounds(env, directions, rho)[1]


@njit(cache=True)
def _piece_bounds(normals, px, values, sizes, pad, piece):
    """Bounds ``(low, top)`` on the environment readable from the piece ``[xa, xb] x [ya, yb]``
    of one texel cell (level-0 texel coordinates) seen from the pixel ``px``: its
    bilinear normals lie in the cone of its corner normals; the reflection's cone is
    twice as wide, plus ``pad`` (the lookup's own blur). ``piece = (xa, xb, ya, yb)``."""
    xa, xb, ya, yb = piece
    ax = ay = az = 0.0
    ws = np.empty((4, 3))
    for q in range(4):
        tx, ty, tz = _bilinear_normal(normals, xb if q & 1 else xa, yb if q >> 1 else ya)
        wx, wy, wz = to_world(tx, ty, tz, px.tangent, px.bitangent, px.normal)
        ln = math.sqrt(wx * wx + wy * wy + wz * wz)
        ws[q, 0], ws[q, 1], ws[q, 2] = wx / ln, wy / ln, wz / ln
        ax += ws[q, 0]
        ay += ws[q, 1]
        az += ws[q, 2]
    la = math.sqrt(ax * ax + ay * ay + az * az)
    if la == 0.0:
        top_level = sizes.shape[1] - 1
        return values[1, sizes[0, top_level]], values[0, sizes[0, top_level]]
    ax /= la
    ay /= la
    az /= la
    rho = 0.0
    for q in range(4):
        cs = ws[q, 0] * ax + ws[q, 1] * ay + ws[q, 2] * az
        rho = max(rho, math.acos(min(max(cs, -1.0), 1.0)))
    vx, vy, vz = px.to_camera
    nv = ax * vx + ay * vy + az * vz
    return cap_bounds(values, sizes, 2.0 * nv * ax - vx, 2.0 * nv * ay - vy, 2.0 * nv * az - vz, 2.0 * rho + pad)


@njit(cache=True)
def node_bounds(normals, px, values, sizes, pad, x0, y0, sx, sy):
    """Bounds ``(low, top)`` on the environment the samples of the rectangle ``[x0, x0 + sx]
    x [y0, y0 + sy]`` (level-0 texel coordinates) can read: over its pieces (the rectangle
    cut by the texel cell lines) the min and max of :func:`_piece_bounds`."""
    top = 0.0
    low = np.inf
    xa = x0
    while xa < x0 + sx:
        xb = min(x0 + sx, math.floor(xa) + 1.0)
        ya = y0
        while ya < y0 + sy:
            yb = min(y0 + sy, math.floor(ya) + 1.0)
            lo, hi = _piece_bounds(normals, px, values, sizes, pad, (xa, xb, ya, yb))
            top = max(top, hi)
            low = min(low, lo)
            ya = yb
        xa = xb
    return low, top

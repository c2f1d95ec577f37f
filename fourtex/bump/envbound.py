"""Upper bounds on what an environment map shows inside a cone of directions: the max mip the converged bump reference uses to find highlights it may have missed.

A reference sample reads the level-0 environment bilinearly along one reflected
direction. Every direction within ``rho`` radians of an axis ``r`` lies in a
latitude-longitude box around ``r``; the largest level-0 texel (max channel) inside the
box bounds every bilinear reading there. :func:`max_mip` reduces level 0 by 2 x 2 maxima
so that the box is read on the finest level where it spans at most CAP_BLOCKS + 1
texels per axis. The cones come from the normal map: the renormalised bilinear normals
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

__all__ = ["MaxMip", "CAP_BLOCKS", "max_mip", "cone_bound", "cap_max", "node_cap"]

#: The cone's lat-long box is read on the finest max-mip level where it spans at most
#: CAP_BLOCKS + 1 texels per axis.
CAP_BLOCKS = 4


class MaxMip(NamedTuple):
    """The max mip of an environment's level 0 (max over channels), packed.

    Attributes
    ----------
    data : ndarray (P,) float64
        Every level, row-major, level after level (the last is 1 x 1: the map's maximum).
    offsets, widths, heights : ndarray (levels,) int64
        First texel of each level in ``data``, and its size.
    """

    data: np.ndarray
    offsets: np.ndarray
    widths: np.ndarray
    heights: np.ndarray


def max_mip(env) -> MaxMip:
    """Levels of the environment's level-0 radiance (max over channels) reduced by 2 x 2
    maxima (x wraps, odd sizes repeat their last row / first column) down to 1 x 1: what
    bounds the radiance read inside a cone."""
    lv = np.asarray(env.level(0)).max(axis=2)
    levels = [lv]
    while lv.shape[0] > 1 or lv.shape[1] > 1:
        if lv.shape[1] % 2:
            lv = np.concatenate([lv, lv[:, :1]], axis=1) if lv.shape[1] > 1 else lv
        if lv.shape[0] % 2:
            lv = np.concatenate([lv, lv[-1:]], axis=0) if lv.shape[0] > 1 else lv
        hh, ww = lv.shape
        lv = lv.reshape(max(hh // 2, 1), min(hh, 2), max(ww // 2, 1), min(ww, 2)).max(axis=(1, 3))
        levels.append(lv)
    offs = np.cumsum([0] + [x.size for x in levels[:-1]]).astype(np.int64)
    return MaxMip(np.concatenate([x.ravel() for x in levels]), offs,
                  np.array([x.shape[1] for x in levels], np.int64), np.array([x.shape[0] for x in levels], np.int64))


def placeholder_mip() -> MaxMip:
    """A 1 x 1 max mip of 0 (Phong shading has no environment, hence no bound to test)."""
    z = np.zeros(1, np.int64)
    return MaxMip(np.zeros(1), z, z + 1, z + 1)


@njit(cache=True)
def _block_max(mm, off, w, a, b, ylo, yhi, j):
    """Max of level ``j`` over level-0 columns a..b (0 <= a <= b < W0) and rows ylo..yhi."""
    top = 0.0
    for yb in range(ylo >> j, (yhi >> j) + 1):
        for xb in range(a >> j, (b >> j) + 1):
            top = max(top, mm[off + yb * w + xb])
    return top


@njit(cache=True)
def cap_max(mip, rx, ry, rz, rho):
    """An upper bound on the level-0 environment (max channel) read bilinearly along any
    direction within ``rho`` radians of ``r`` (the lat-long box of the cap, on the max mip)."""
    mm, moffs, mws, mhs = mip.data, mip.offsets, mip.widths, mip.heights
    w0 = mws[0]
    h0 = mhs[0]
    top_level = moffs.shape[0] - 1
    rn = math.sqrt(rx * rx + ry * ry + rz * rz)
    if not rho < 0.5 * math.pi or rn == 0.0:
        return mm[moffs[top_level]]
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
        return _block_max(mm, moffs[j], mws[j], x0, x1, y0, y1, j)
    if a <= b and x1 - x0 + 1 < w0:   # the whole interval wrapped by one period
        return _block_max(mm, moffs[j], mws[j], a, b, y0, y1, j)
    return max(_block_max(mm, moffs[j], mws[j], a, w0 - 1, y0, y1, j),
               _block_max(mm, moffs[j], mws[j], 0, b, y0, y1, j))


@njit(cache=True)
def _cap_many(mip, d, rho, out):
    for n in range(d.shape[0]):
        out[n] = cap_max(mip, d[n, 0], d[n, 1], d[n, 2], rho[n])


def cone_bound(env, directions, rho) -> np.ndarray:
    """Upper bounds (N,) on the level-0 radiance (max channel, bilinear) the environment
    shows along any direction within ``rho`` radians of ``directions (N, 3)`` (the bound
    the tiled reference uses for hidden highlights)."""
    d = np.ascontiguousarray(np.asarray(directions, dtype=np.float64).reshape(-1, 3))
    r = np.ascontiguousarray(np.broadcast_to(np.asarray(rho, dtype=np.float64), (d.shape[0],)))
    out = np.empty(d.shape[0])
    _cap_many(max_mip(env), d, r, out)
    return out


@njit(cache=True)
def _piece_cap(normals, px, mip, pad, xa, xb, ya, yb):
    """Brightest environment readable from the piece ``[xa, xb] x [ya, yb]`` of one texel
    cell (level-0 texel coordinates) seen from the pixel ``px``: its bilinear normals lie
    in the cone of its corner normals; the reflection's cone is twice as wide, plus
    ``pad`` (the lookup's own blur)."""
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
        return mip.data[mip.offsets[mip.offsets.shape[0] - 1]]
    ax /= la
    ay /= la
    az /= la
    rho = 0.0
    for q in range(4):
        cs = ws[q, 0] * ax + ws[q, 1] * ay + ws[q, 2] * az
        rho = max(rho, math.acos(min(max(cs, -1.0), 1.0)))
    vx, vy, vz = px.to_camera
    nv = ax * vx + ay * vy + az * vz
    return cap_max(mip, 2.0 * nv * ax - vx, 2.0 * nv * ay - vy, 2.0 * nv * az - vz, 2.0 * rho + pad)


@njit(cache=True)
def node_cap(normals, px, mip, pad, x0, y0, sx, sy):
    """Brightest environment the samples of the rectangle ``[x0, x0 + sx] x [y0, y0 + sy]``
    (level-0 texel coordinates) can read: the max over its pieces (the rectangle cut by
    the texel cell lines) of :func:`_piece_cap`."""
    top = 0.0
    xa = x0
    while xa < x0 + sx:
        xb = min(x0 + sx, math.floor(xa) + 1.0)
        ya = y0
        while ya < y0 + sy:
            yb = min(y0 + sy, math.floor(ya) + 1.0)
            top = max(top, _piece_cap(normals, px, mip, pad, xa, xb, ya, yb))
            ya = yb
        xa = xb
    return top

"""The converged shade-averaging reference: refine until successive estimates agree, where they still change.

:func:`fourtex.bump.shading.shade_bump` with ``method="reference"`` shades the
renormalised bilinear normals on one lattice of ``reference_spacing`` texels inside the
pixel's footprint. The integrand is sharp: a mirror-like plate reflects a sun of one
environment texel (radiance 60 in ``sky.exr``), and where the normals turn fast (1.46 rad
inside one texel at a reed's crease) its streak is ~0.02 texel wide, so uniform lattices
of 1/16 and 1/32 texel still differ by 0.036 RMS on the full reeded frame. This driver
refines only where needed (docs/bump-reference.md has the measurements):

* **Tiled footprints** (wide ones, ``sigma * l2 >= TEXEL_SUM_MIN_STD``, whose first three
  levels fit ``bump_max_samples``): the footprint's window is cut into square tiles of
  TILE_STEPS x TILE_STEPS points of the first lattice (spacing ``h``). A node is such a
  rectangle of points with spacings ``(dx, dy)`` shaded on three nested levels -- its
  lattice, the midpoints and the quarter points along its **axis** (the direction its
  normals turn most) -- so each node has two successive pairs of estimates of its mean.
  While the pixel's error estimate exceeds ``tolerance``, each round splits the leaves
  whose weighted change exceeds their share of the tolerance by at least SELECT of the
  worst leaf's excess into four along their axis (worst first; a split that would pass
  ``bump_max_samples`` stops the pixel: **capped**), down to ``refinements`` splits. A
  leaf may also have missed a highlight narrower than its spacing: its normals lie in
  cones (per texel-cell piece: bilinear normals are positive combinations of the
  piece's corner normals; reflection at most doubles angles), whose lat-long box on a
  max mip of the environment (:func:`max_mip`) bounds what it can read; until a sample
  reached SEEN times that bound, the shortfall over 4 TILE_STEPS (one of its columns) counts as
  a possible **hidden** contribution, both in its excess and in the error estimate.
  Phong shading has no environment and no hidden term.
* **Other footprints** (narrow screen grids, and huge ones): per pixel, whole lattices
  at ``h``, ``h / sqrt 2``, ``h / 2``, then ``2 refinements`` more ``sqrt 2`` steps while
  either of the pixel's last two successive pairs differs by more than ``tolerance``
  (a pixel at the cap stops after the first three: capped).

A pixel's **error estimate** is the larger of its last two successive changes (tiled: the
leaves' signed changes of their means, weighted as in the estimate, plus the hidden
terms), max over channels; pixels above ``tolerance`` are **unconverged**. It is an
estimate, not a bound (``tests/bump/test_reference_converged.py`` checks it against an
exact reference of the reeded map, whose normals do not vary along ``t``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from fourtex._kernels.frames import to_world
from fourtex.bump.envmap import CUT
from fourtex.bump.shading import (
    MAX_REFERENCE_SPACING,
    REFERENCE_MAX_SAMPLES,
    REFERENCE_MIN_SAMPLES,
    REFERENCE_SPACING,
    TEXEL_SUM_MIN_STD,
    WINDOW,
    BumpStats,
    _bilinear_normal,
    _Frames,
    _lattice_form,
    _pixel,
    _shade_iso,
    shade_bump,
)
from fourtex.sampling.footprint import footprint

__all__ = ["DEFAULT_TOLERANCE", "DEFAULT_REFINEMENTS", "REFINE_FACTOR", "ReferenceReport", "max_mip", "cone_bound",
           "converged_reference", "capped_pixels"]

#: Agreement wanted between successive estimates, linear radiance per channel. The sky's
#: sun reaches ~3.6 in the sample scenes; 1e-2 is 0.3 % of it and about 1/40 of the
#: bump rows' RMSEs (0.2-0.7), so the floor it leaves cannot reorder them.
DEFAULT_TOLERANCE = 1e-2
#: Splits of a tiled node (its finest spacing along its axis h / 4^(1 + R): 0.002 texel at
#: h = 0.5); per-pixel refinement runs 2 R more sqrt 2 steps. Measured on 12 of the
#: hardest full-frame reeded pixels: 3 and 5 give the same result (0.0007 RMS from exact).
DEFAULT_REFINEMENTS = 3
#: Spacing divisor per step: sqrt 2 doubles the samples (as the texture reference does).
REFINE_FACTOR = math.sqrt(2.0)


@dataclass
class ReferenceReport:
    """Convergence of :func:`converged_reference` for N pixels.

    Attributes
    ----------
    error : ndarray (N,)
        Estimated error per pixel: max over channels and over the last two pairs of
        successive estimates of their difference.
    spacing : ndarray (N,)
        The finest spacing each pixel was shaded at, level-0 texels.
    unconverged : ndarray (N,) bool
        ``error > tolerance`` after the last refinement.
    capped : ndarray (N,) bool
        The pixel's finest lattice hit the sample cap (it was not refined past it).
    tolerance : float
    passes : int
        Shading passes run (3 + refinements that had pixels left).
    samples : int
        Shading samples over all passes.
    """

    error: np.ndarray
    spacing: np.ndarray
    unconverged: np.ndarray
    capped: np.ndarray
    tolerance: float
    passes: int = 0
    samples: int = 0

    def summary(self) -> dict:
        """JSON-ready counts: pixels, unconverged, capped, rms/max error, passes, samples."""
        e = self.error
        return {"pixels": int(e.size), "unconverged": int(self.unconverged.sum()), "capped": int(self.capped.sum()),
                "rms_error_estimate": float(np.sqrt(np.mean(e ** 2))) if e.size else 0.0,
                "max_error_estimate": float(e.max()) if e.size else 0.0, "tolerance": self.tolerance,
                "passes": self.passes, "samples": self.samples,
                "finest_spacing": float(self.spacing.min()) if e.size else math.nan}


def capped_pixels(J, *, sigma: float, spacing: float, max_samples: int) -> np.ndarray:
    """Which pixels the reference kernel samples more coarsely than ``spacing`` (its cap rule).

    ``J (N, 2, 2)`` in level-0 texels per pixel. Wide footprints (minor-axis std
    ``sigma * l2 >= TEXEL_SUM_MIN_STD``) sum a lattice of ``pi (3 sigma)^2 |det J| / h^2``
    points, narrow ones a screen grid of ``n1 x n2`` (>= REFERENCE_MIN_SAMPLES per axis).
    """
    J = np.asarray(J, dtype=np.float64)
    if J.shape[0] == 0:
        return np.zeros(0, bool)
    fp = footprint(J, n_levels=1)
    R = WINDOW * sigma
    det = np.abs(J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0])
    wide = sigma * fp.l2 >= TEXEL_SUM_MIN_STD
    area = math.pi * R * R * det / (spacing * spacing)
    n1 = np.maximum(REFERENCE_MIN_SAMPLES, np.ceil(2.0 * R * fp.l1 / spacing) + 1)
    n2 = np.maximum(REFERENCE_MIN_SAMPLES, np.ceil(2.0 * R * fp.l2 / spacing) + 1)
    return np.where(wide, area > max_samples, n1 * n2 > max_samples)


# --------------------------------------------------------------------------- tiled kernel

#: Points per side of a node (a root tile is 2 x 2 texels at the default spacing 0.5);
#: 4 also makes a point's index along the axis its child's number.
TILE_STEPS = 4
#: Levels of every node (its lattice, the midpoints, the quarter points: two pairs).
BASE_LEVELS = 3
#: Each round splits the leaves whose excess over their share of the tolerance is at
#: least SELECT times the worst leaf's (the sun's streak first, quadrature noise last).
SELECT = 0.25
#: A node has seen the brightest environment its cones can read once a sample reached
#: SEEN times it (a bilinear texel's peak is only met at its centre); until then the
#: shortfall counts as a possible hidden highlight. Measured on 300 full-frame reeded
#: pixels against the exact reference: 0 leaves 2 pixels off by > 2 tol while reported
#: converged; 0.03 none (0.0014 RMS, 8 % slower); 0.1 0.0004 RMS but 1.5x slower.
SEEN = 0.03
#: Leaves whose weighted change passes OUTLIER times their share count with |change| in
#: the pixel's error estimate; the rest sum with their signs (quadrature noise cancels).
OUTLIER = 4.0
#: The cone's lat-long box is read on the finest max-mip level where it spans at most
#: CAP_BLOCKS + 1 texels per axis.
CAP_BLOCKS = 4


@njit(cache=True)
def _add_points(normals, px, sh, S, t, x0, y0, dx, dy, mx, my, u0, w0, m00, m01, m11, R, sigma, one):
    """Shade the midpoints ``(x0 + (i + 1/2) dx, y0 + (j + 1/2) dy)``, ``i < mx, j < my``, inside
    ``|J^-1 (p - u0)| <= R`` into ``S[t]`` (Gaussian weights); returns ``(weight sum, points,
    brightest sample)`` (max over channels; ``one`` (1, C) scratch)."""
    wsum = 0.0
    cnt = 0
    top = 0.0
    inv = 1.0 / (2.0 * sigma * sigma)
    C = S.shape[1]
    for j in range(my):
        v = y0 + (j + 0.5) * dy
        dv = v - w0
        disc = (m01 * m01 - m00 * m11) * dv * dv + m00 * R * R
        if disc < 0.0:
            continue
        sq = math.sqrt(disc)
        lo = max(0, int(math.ceil((u0 + (-m01 * dv - sq) / m00 - x0) / dx - 0.5)))
        hi = min(mx - 1, int(math.floor((u0 + (-m01 * dv + sq) / m00 - x0) / dx - 0.5)))
        for i in range(lo, hi + 1):
            u = x0 + (i + 0.5) * dx
            du = u - u0
            g = math.exp(-(m00 * du * du + 2.0 * m01 * du * dv + m11 * dv * dv) * inv)
            tx, ty, tz = _bilinear_normal(normals, u, v)
            nx, ny, nz = to_world(tx, ty, tz, px.tangent, px.bitangent, px.normal)
            ln = math.sqrt(nx * nx + ny * ny + nz * nz)
            if ln == 0.0:   # as a lobe of no direction: the geometric normal
                nx, ny, nz = px.normal
            else:
                nx, ny, nz = nx / ln, ny / ln, nz / ln
            for c in range(C):
                one[0, c] = 0.0
            _shade_iso(nx, ny, nz, 0.0, 1.0, px, sh, one, 0)
            for c in range(C):
                S[t, c] += g * one[0, c]
                top = max(top, one[0, c])
            wsum += g
            cnt += 1
    return wsum, cnt, top


@njit(cache=True)
def _refine_tile(normals, px, sh, S, W, cnt, dprev, dlast, mean, t, level, geo, u0, w0, m00, m01, m11, R, sigma,
                 one, vmax):
    """Shade node ``t`` (``geo[t]``: x0, y0, dx, dy, depth, leaf, axis) at level ``level``: the
    midpoint rule of its TILE_STEPS x TILE_STEPS cells of ``dx x dy``, each cut into
    ``2^level`` along its axis (midpoints, not nested lattices: a nested lattice is a
    one-sided rule whose boundary error only cancels between equal neighbours). ``S[t]``,
    ``W[t]`` become this level's sums; ``cnt[t]`` counts every sample; the last two signed
    changes of its mean per channel (a node that had no point before counts its whole
    mean) and its brightest sample ``vmax[t]`` are kept."""
    C = S.shape[1]
    had = W[t] > 0.0
    for c in range(C):
        mean[c] = S[t, c] / W[t] if had else 0.0
        S[t, c] = 0.0
    x0, y0, dx, dy, axis = geo[t, 0], geo[t, 1], geo[t, 2], geo[t, 3], geo[t, 6]
    f = 1 << level
    fx = 1 if axis != 0.0 else f
    fy = f // fx
    w, n, top = _add_points(normals, px, sh, S, t, x0, y0, dx / fx, dy / fy, TILE_STEPS * fx, TILE_STEPS * fy,
                            u0, w0, m00, m01, m11, R, sigma, one)
    vmax[t] = max(vmax[t], top)
    W[t] = w
    cnt[t] += n
    for c in range(C):
        dprev[t, c] = dlast[t, c]
        dlast[t, c] = S[t, c] / W[t] - mean[c] if W[t] > 0.0 else 0.0


@njit(cache=True)
def _node_axis(normals, x0, y0, sx, sy):
    """The axis (0: x, 1: y) along which the bilinear normals turn more across the node
    (probed on its 3 x 3 corners and midpoints; pieces of cells are bilinear)."""
    tx = 0.0
    ty = 0.0
    for a in range(3):
        for b in range(2):
            n1 = _bilinear_normal(normals, x0 + 0.5 * b * sx, y0 + 0.5 * a * sy)
            n2 = _bilinear_normal(normals, x0 + 0.5 * (b + 1) * sx, y0 + 0.5 * a * sy)
            tx += math.sqrt((n1[0] - n2[0]) ** 2 + (n1[1] - n2[1]) ** 2 + (n1[2] - n2[2]) ** 2)
            n1 = _bilinear_normal(normals, x0 + 0.5 * a * sx, y0 + 0.5 * b * sy)
            n2 = _bilinear_normal(normals, x0 + 0.5 * a * sx, y0 + 0.5 * (b + 1) * sy)
            ty += math.sqrt((n1[0] - n2[0]) ** 2 + (n1[1] - n2[1]) ** 2 + (n1[2] - n2[2]) ** 2)
    return 0.0 if tx >= ty else 1.0


@njit(cache=True, inline="always")
def _node_error(dprev, dlast, k):
    """Largest |change| of node ``k`` over channels and its last two pairs."""
    e = 0.0
    for c in range(dprev.shape[1]):
        e = max(e, abs(dprev[k, c]), abs(dlast[k, c]))
    return e


def max_mip(env) -> tuple:
    """Levels of the environment's level-0 radiance (max over channels) reduced by 2 x 2
    maxima (x wraps, odd sizes repeat their last row / first column) down to 1 x 1, packed
    as ``(data, offsets, widths, heights)``: what bounds the radiance read inside a cone."""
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
    return (np.concatenate([x.ravel() for x in levels]), offs, np.array([x.shape[1] for x in levels], np.int64),
            np.array([x.shape[0] for x in levels], np.int64))


@njit(cache=True)
def _block_max(mm, off, w, a, b, ylo, yhi, j):
    """Max of level ``j`` over level-0 columns a..b (0 <= a <= b < W0) and rows ylo..yhi."""
    top = 0.0
    for yb in range(ylo >> j, (yhi >> j) + 1):
        for xb in range(a >> j, (b >> j) + 1):
            top = max(top, mm[off + yb * w + xb])
    return top


@njit(cache=True)
def _cap_max(mm, moffs, mws, mhs, rx, ry, rz, rho):
    """An upper bound on the level-0 environment (max channel) read bilinearly along any
    direction within ``rho`` radians of ``r`` (the lat-long box of the cap, on the max mip)."""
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
def _cap_many(mm, moffs, mws, mhs, d, rho, out):
    for n in range(d.shape[0]):
        out[n] = _cap_max(mm, moffs, mws, mhs, d[n, 0], d[n, 1], d[n, 2], rho[n])


def cone_bound(env, directions, rho) -> np.ndarray:
    """Upper bounds (N,) on the level-0 radiance (max channel, bilinear) the environment
    shows along any direction within ``rho`` radians of ``directions (N, 3)`` (the bound
    the tiled reference uses for hidden highlights)."""
    d = np.ascontiguousarray(np.asarray(directions, dtype=np.float64).reshape(-1, 3))
    r = np.ascontiguousarray(np.broadcast_to(np.asarray(rho, dtype=np.float64), (d.shape[0],)))
    out = np.empty(d.shape[0])
    _cap_many(*max_mip(env), d, r, out)
    return out


@njit(cache=True)
def _piece_cap(normals, px, mm, moffs, mws, mhs, pad, xa, xb, ya, yb):
    """Brightest environment readable from the piece ``[xa, xb] x [ya, yb]`` of one texel
    cell: its bilinear normals are positive combinations of the normals at its corners,
    so they lie in the cone of those; reflection at most doubles angles."""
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
        return mm[moffs[moffs.shape[0] - 1]]
    ax /= la
    ay /= la
    az /= la
    rho = 0.0
    for q in range(4):
        cs = ws[q, 0] * ax + ws[q, 1] * ay + ws[q, 2] * az
        rho = max(rho, math.acos(min(max(cs, -1.0), 1.0)))
    vx, vy, vz = px.to_camera
    nv = ax * vx + ay * vy + az * vz
    return _cap_max(mm, moffs, mws, mhs, 2.0 * nv * ax - vx, 2.0 * nv * ay - vy, 2.0 * nv * az - vz,
                    2.0 * rho + pad)


@njit(cache=True)
def _node_cap(normals, px, mm, moffs, mws, mhs, pad, x0, y0, sx, sy):
    """Brightest environment the node's samples can read: the max over its pieces (the
    node cut by the texel cell lines) of :func:`_piece_cap`."""
    top = 0.0
    xa = x0
    while xa < x0 + sx:
        xb = min(x0 + sx, math.floor(xa) + 1.0)
        ya = y0
        while ya < y0 + sy:
            yb = min(y0 + sy, math.floor(ya) + 1.0)
            top = max(top, _piece_cap(normals, px, mm, moffs, mws, mhs, pad, xa, xb, ya, yb))
            ya = yb
        xa = xb
    return top


@njit(cache=True, inline="always")
def _cell_weight(geo, k, h):
    """Node ``k``'s weight factor per first-lattice cell ``h^2``: its level 2 has 4 points per ``dx dy``."""
    return 0.25 * geo[k, 2] * geo[k, 3] / (h * h)


@njit(cache=True)
def _excess(W, geo, dprev, dlast, gap, k, h, tolerance, wavg, max_depth):
    """How far leaf ``k``'s weighted change -- or its possible hidden highlight, ``gap`` (the
    brightest environment it could read above its brightest sample) over 2 TILE_STEPS -- exceeds its
    share of the tolerance (0: within it, not a leaf, or at the depth limit). Shares: half
    the leaf's weight plus half the mean root weight of its area; they sum to
    ``tolerance`` times the pixel's weight."""
    if geo[k, 5] == 0.0 or W[k] <= 0.0 or geo[k, 4] >= max_depth:
        return 0.0
    area = geo[k, 2] * geo[k, 3] / (h * h)
    wb = W[k] * _cell_weight(geo, k, h)
    e = max(_node_error(dprev, dlast, k), gap[k] / (4.0 * TILE_STEPS))
    return max(0.0, wb * e - tolerance * 0.5 * (wb + wavg * area))


@njit(cache=True)
def _pixel_error(W, geo, dprev, dlast, gap, used, h, tolerance, wavg, acc):
    """The pixel's error estimate, max over channels: the larger of the signed sums of its
    last two changes over the leaves within their share of the tolerance (their quadrature
    noise cancels), plus the weighted |change| of the leaves above it (theirs may not:
    two half-resolved highlights must not cancel), plus the leaves' possible hidden
    highlights (``gap`` / 4 TILE_STEPS); weights as in the estimate; ``acc`` (2, C) scratch."""
    C = dprev.shape[1]
    acc[:, :] = 0.0
    wtot = 0.0
    loose = 0.0
    for k in range(used):
        if geo[k, 5] > 0.0 and W[k] > 0.0:
            area = geo[k, 2] * geo[k, 3] / (h * h)
            f = _cell_weight(geo, k, h) * W[k]
            wtot += f
            loose += f * gap[k] / (4.0 * TILE_STEPS)
            e = _node_error(dprev, dlast, k)
            if f * e > OUTLIER * tolerance * 0.5 * (f + wavg * area):
                loose += f * e
            else:
                for c in range(C):
                    acc[0, c] += f * dprev[k, c]
                    acc[1, c] += f * dlast[k, c]
    e = 0.0
    for c in range(C):
        e = max(e, abs(acc[0, c]), abs(acc[1, c]))
    return (e + loose) / wtot


@njit(cache=True)
def _grow(a, size):
    """``a`` with room for ``size`` rows (doubling), contents kept."""
    if size <= a.shape[0]:
        return a
    shape = (max(size, 2 * a.shape[0]),) + a.shape[1:]
    b = np.zeros(shape, a.dtype)
    b[:a.shape[0]] = a
    return b


@njit(cache=True)
def _new_node(normals, px, sh, mip, pad, gap_test, S, W, cnt, dprev, dlast, vmax, gap, geo, mean, one, k, x0, y0,
              dx, dy, depth, ell):
    """Node ``k``: the rectangle ``x0, y0`` of sides ``TILE_STEPS (dx, dy)``, its axis, levels
    0..2 and its gap; ``ell = (u0, w0, m00, m01, m11, R, sigma)``: the pixel's window."""
    u0, w0, m00, m01, m11, R, sigma = ell
    sx = TILE_STEPS * dx
    sy = TILE_STEPS * dy
    geo[k, 0] = x0
    geo[k, 1] = y0
    geo[k, 2] = dx
    geo[k, 3] = dy
    geo[k, 4] = depth
    geo[k, 5] = 1.0
    geo[k, 6] = _node_axis(normals, x0, y0, sx, sy)
    for level in range(BASE_LEVELS):
        _refine_tile(normals, px, sh, S, W, cnt, dprev, dlast, mean, k, level, geo, u0, w0, m00, m01, m11,
                     R, sigma, one, vmax)
    gap[k] = 0.0
    if gap_test and sh.mode == 0 and W[k] > 0.0:
        gap[k] = max(0.0, SEEN * _node_cap(normals, px, mip[0], mip[1], mip[2], mip[3], pad, x0, y0, sx, sy)
                     - vmax[k])


@njit(cache=True)
def _tiled_kernel(s, t_, J, fr, sh, mip, gap_test, normals, sigma, h, tolerance, max_depth, max_samples, out, err,
                  depth_out, counts, capped):
    """The tiled converged reference of wide footprints (module docstring) into ``out (N, C)``;
    per pixel its error estimate, deepest subdivision, samples and whether the cap stopped it.

    A node is a rectangle of TILE_STEPS x TILE_STEPS lattice points of spacings (dx, dy)
    refined twice along its axis (levels 1, 2); the roots have ``dx = dy = h``. While the
    pixel's error estimate exceeds the tolerance, each round splits the leaves whose
    excess over their share of it is within SELECT of the worst into four along their
    axis (their level 0 is its level 2), while the depth and the sample cap allow.
    """
    H = normals.shape[0]
    Wn = normals.shape[1]
    C = out.shape[1]
    R = WINDOW * sigma
    T = TILE_STEPS * h
    mean = np.empty(C)
    one = np.empty((1, C))
    acc = np.empty((2, C))
    for n in range(s.shape[0]):
        px = _pixel(fr, n)
        # The lookup's blur beyond level 0 spreads the map's maxima by its kernel's cut.
        pad = 0.0
        if sh.mode == 0 and px.ray_var > 0.0 and 1.0 / px.ray_var < sh.env_kappa0:
            x = 0.5 * math.log2(sh.env_kappa0 * px.ray_var)
            pad = math.sqrt(2.0 * CUT * 4.0 ** (math.floor(x) + 1.0) / sh.env_kappa0)
        u0 = (s[n] - math.floor(s[n])) * Wn - 0.5
        w0 = (t_[n] - math.floor(t_[n])) * H - 0.5
        m00, m01, m11, hv, _area = _lattice_form(J, n, R, h)
        hu = R * math.sqrt(J[n, 0, 0] * J[n, 0, 0] + J[n, 0, 1] * J[n, 0, 1])
        ell = (u0, w0, m00, m01, m11, R, sigma)
        ax = int(math.floor((u0 - hu) / T))
        by = int(math.floor((w0 - hv) / T))
        nx = int(math.floor((u0 + hu) / T)) - ax + 1
        nt = nx * (int(math.floor((w0 + hv) / T)) - by + 1)
        room = nt + 64
        S = np.zeros((room, C))
        W = np.zeros(room)
        cnt = np.zeros(room, np.int64)
        dprev = np.zeros((room, C))
        dlast = np.zeros((room, C))
        vmax = np.zeros(room)
        gap = np.zeros(room)
        geo = np.zeros((room, 7))   # x0, y0, dx, dy, depth, leaf 0/1, axis 0/1
        total = 0
        for k in range(nt):
            _new_node(normals, px, sh, mip, pad, gap_test, S, W, cnt, dprev, dlast, vmax, gap, geo, mean, one, k,
                      (ax + k % nx) * T, (by + k // nx) * T, h, h, 0, ell)
            total += cnt[k]
        wtot = 0.0
        full = 0
        for k in range(nt):
            if W[k] > 0.0:
                wtot += W[k] * _cell_weight(geo, k, h)
                full += 1
        if full == 0:
            counts[n] = 0
            continue
        wavg = wtot / full
        cap = 0
        deepest = 0
        used = nt
        while _pixel_error(W, geo, dprev, dlast, gap, used, h, tolerance, wavg, acc) > tolerance:
            worst = 0.0
            for k in range(used):
                worst = max(worst, _excess(W, geo, dprev, dlast, gap, k, h, tolerance, wavg, max_depth))
            if worst == 0.0:
                break
            # This round's leaves, worst first; past the sample cap the rest wait (capped).
            sel = np.empty(used, np.int64)
            exc = np.empty(used)
            ns = 0
            for k in range(used):
                e = _excess(W, geo, dprev, dlast, gap, k, h, tolerance, wavg, max_depth)
                if e >= SELECT * worst:
                    sel[ns] = k
                    exc[ns] = -e
                    ns += 1
            order = np.argsort(exc[:ns], kind="mergesort")
            stop = False
            for o in range(ns):
                k = sel[order[o]]
                # A split shades four children of the node's points each.
                if total + 4 * cnt[k] > max_samples:
                    cap = 1
                    stop = True
                    break
                room = used + 4
                S = _grow(S, room)
                W = _grow(W, room)
                cnt = _grow(cnt, room)
                dprev = _grow(dprev, room)
                dlast = _grow(dlast, room)
                vmax = _grow(vmax, room)
                gap = _grow(gap, room)
                geo = _grow(geo, room)
                geo[k, 5] = 0.0
                dx, dy = geo[k, 2], geo[k, 3]
                along_x = 1.0 - geo[k, 6]
                cdx = dx * (1.0 - 0.75 * along_x)
                cdy = dy * (0.25 + 0.75 * along_x)
                for q in range(4):
                    cx = geo[k, 0] + q * TILE_STEPS * cdx * along_x
                    cy = geo[k, 1] + q * TILE_STEPS * cdy * (1 - along_x)
                    _new_node(normals, px, sh, mip, pad, gap_test, S, W, cnt, dprev, dlast, vmax, gap, geo, mean,
                              one, used + q, cx, cy, cdx, cdy, geo[k, 4] + 1, ell)
                    total += cnt[used + q]
                used += 4
                deepest = max(deepest, int(geo[k, 4]) + 1)
            if stop:
                break
        wtot = 0.0
        for c in range(C):
            out[n, c] = 0.0
        for k in range(used):
            if geo[k, 5] > 0.0 and W[k] > 0.0:
                f = _cell_weight(geo, k, h)
                wtot += W[k] * f
                for c in range(C):
                    out[n, c] += S[k, c] * f
        for c in range(C):
            out[n, c] /= wtot
        err[n] = _pixel_error(W, geo, dprev, dlast, gap, used, h, tolerance, wavg, acc)
        depth_out[n] = deepest
        counts[n] = total
        capped[n] = cap


def _mip(shading):
    """The max mip of an envmap model (a 1 x 1 placeholder under Phong, which has no gap test)."""
    if shading.mode == 0 and shading.env is not None:
        return max_mip(shading.env)
    z = np.zeros(1, np.int64)
    return np.zeros(1), z, z + 1, z + 1


def _frames_at(frames, idx):
    return tuple(np.asarray(a)[idx] for a in frames)


def converged_reference(normal_map, shading, s, t, J, frames, *, sigma: float = 0.5, pixel_angle: float = 0.0,
                        bump_scale: float = 1.0, max_samples: int = REFERENCE_MAX_SAMPLES,
                        spacing: float = REFERENCE_SPACING, tolerance: float = DEFAULT_TOLERANCE,
                        refinements: int = DEFAULT_REFINEMENTS, stats: BumpStats | None = None):
    """The shade-averaging reference refined until successive estimates agree (module docstring).

    Parameters
    ----------
    normal_map, shading, s, t, J, frames, sigma, pixel_angle, bump_scale :
        As :func:`fourtex.bump.shading.shade_bump`.
    max_samples : int
        Sample cap per pixel: of every lattice (narrow footprints), of all levels together
        (tiled footprints).
    spacing : float
        The first lattice's spacing, level-0 texels, in (0, 0.5].
    tolerance : float
        > 0, linear radiance per channel.
    refinements : int
        >= 0: splits of a tiled node (finest spacing along its axis ``spacing / 4^(1 +
        refinements)``); other pixels run ``2 refinements`` lattices after the first three.
    stats : BumpStats, optional
        Counts of the *final* estimates (pixels once; samples over every pass;
        ``reference_capped``: pixels the cap stopped).

    Returns
    -------
    radiance : ndarray (N, C)
    report : ReferenceReport
    """
    if not tolerance > 0 or not math.isfinite(tolerance):
        raise ValueError(f"tolerance must be a finite number > 0, got {tolerance!r}")
    if isinstance(refinements, bool) or not isinstance(refinements, (int, np.integer)) or refinements < 0:
        raise ValueError(f"refinements must be an integer >= 0, got {refinements!r}")
    if not 0.0 < spacing <= MAX_REFERENCE_SPACING:
        raise ValueError(f"spacing must be in (0, {MAX_REFERENCE_SPACING}], got {spacing!r}")
    s = np.ascontiguousarray(s, dtype=np.float64)
    t = np.ascontiguousarray(t, dtype=np.float64)
    J = np.ascontiguousarray(J, dtype=np.float64)
    n = s.shape[0]
    kw = dict(sigma=sigma, pixel_angle=pixel_angle, bump_scale=bump_scale)
    C = shading.channels
    est = np.zeros((n, C))
    err = np.zeros(n)
    finest = np.full(n, float(spacing))
    capped = np.zeros(n, bool)
    samples = 0
    peak = 0
    passes = 0
    # Wide footprints whose first three levels fit the cap are tiled; the rest (narrow
    # screen grids, huge footprints) are refined per pixel.
    tiled = np.zeros(n, bool)
    if n:
        tiled = (sigma * footprint(J, n_levels=1).l2 >= TEXEL_SUM_MIN_STD) & \
            ~capped_pixels(J, sigma=sigma, spacing=spacing / REFINE_FACTOR ** (BASE_LEVELS - 1),
                           max_samples=max_samples)
    idx = np.flatnonzero(tiled)
    if idx.size:
        T, B, N, V = (np.ascontiguousarray(np.asarray(a, dtype=np.float64)[idx]) for a in frames)
        fr = _Frames(T, B, N, V, np.full(idx.size, (sigma * pixel_angle) ** 2))
        out = np.zeros((idx.size, C))
        e, lev, cnt, cap = np.zeros(idx.size), np.zeros(idx.size, np.int64), np.zeros(idx.size, np.int64), \
            np.zeros(idx.size, np.int64)
        _tiled_kernel(s[idx], t[idx], J[idx], fr, shading.shader(), _mip(shading), True,
                      normal_map.normals(bump_scale), float(sigma),
                      float(spacing), float(tolerance), int(refinements), int(max_samples),
                      out, e, lev, cnt, cap)
        empty = cnt == 0   # no lattice point in the window (cannot happen for std >= 2h): per pixel
        tiled[idx[empty]] = False
        keep = ~empty
        est[idx[keep]] = out[keep]
        err[idx[keep]] = e[keep]
        finest[idx[keep]] = spacing / 4.0 ** (1 + lev[keep])
        capped[idx[keep]] = cap[keep] > 0
        samples += int(cnt.sum())
        peak = int(cnt.max())
        passes = BASE_LEVELS + 2 * int(lev.max())
    rest = np.flatnonzero(~tiled)
    if rest.size:
        r = _per_pixel(normal_map, shading, s[rest], t[rest], J[rest], _frames_at(frames, rest), kw,
                       max_samples, spacing, tolerance, 2 * int(refinements))
        est[rest], err[rest], finest[rest], capped[rest] = r[0], r[1], r[2], r[3]
        passes = max(passes, r[4])
        samples += r[5]
        peak = max(peak, r[6])
    report = ReferenceReport(err, finest, err > tolerance, capped, float(tolerance), passes, samples)
    if stats is not None:
        stats.pixels += n
        stats.reference_samples += samples
        stats.reference_capped += int(capped.sum())
        stats.max_samples_per_pixel = max(stats.max_samples_per_pixel, peak)
    return est, report


def _per_pixel(normal_map, shading, s, t, J, frames, kw, max_samples, spacing, tolerance, refinements):
    """Per-pixel refinement of whole lattices (narrow footprints and those capped at the
    first levels): ``(radiance, error, finest spacing, capped, passes, samples, peak)``."""
    n = s.shape[0]
    work = BumpStats()

    def shade(idx, h, cap):
        st = BumpStats()
        out = shade_bump(normal_map, "reference", shading, s[idx], t[idx], J[idx], _frames_at(frames, idx),
                         max_samples=int(cap), reference_spacing=float(h), stats=st, **kw)
        work.reference_samples += st.reference_samples
        work.max_samples_per_pixel = max(work.max_samples_per_pixel, st.max_samples_per_pixel)
        return out

    every = np.arange(n)
    h, cap = float(spacing), int(max_samples)
    est = shade(every, h, cap)
    diffs = []
    for _ in range(2):
        h = h / REFINE_FACTOR
        new = shade(every, h, cap)
        diffs.append(np.max(np.abs(new - est), axis=1))
        est = new
    d_prev, d_last = diffs
    finest = np.full(n, h)
    # Pixels at the cap sample every step-th lattice point: a finer spacing only raises
    # the step, so they stop after the first three lattices (reported as capped).
    capped = capped_pixels(J, sigma=kw["sigma"], spacing=h, max_samples=cap)
    passes = 3
    active = np.flatnonzero(((d_last > tolerance) | (d_prev > tolerance)) & ~capped)
    for _ in range(int(refinements)):
        if active.size == 0:
            break
        h = h / REFINE_FACTOR
        new = shade(active, h, cap)
        d = np.max(np.abs(new - est[active]), axis=1)
        est[active] = new
        d_prev[active] = d_last[active]
        d_last[active] = d
        finest[active] = h
        passes += 1
        now_capped = capped_pixels(J[active], sigma=kw["sigma"], spacing=h, max_samples=cap)
        capped[active] = now_capped
        active = active[((d > tolerance) | (d_prev[active] > tolerance)) & ~now_capped]
    return est, np.maximum(d_prev, d_last), finest, capped, passes, work.reference_samples, \
        work.max_samples_per_pixel

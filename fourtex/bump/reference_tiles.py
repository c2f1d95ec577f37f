"""The tiled kernel of the converged bump reference: adaptive midpoint rules on kd nodes of each wide footprint.

:mod:`fourtex.bump.reference` has the method and its measurements; this module is its
compiled part. A pixel's window (the Gaussian pixel filter over ``|J^-1 d| <= 3 sigma``,
in level-0 texels) is cut into root tiles of TILE_STEPS x TILE_STEPS points of the first
lattice (spacing ``h``). A **node** is a rectangle ``[x0, x0 + 4 dx] x [y0, y0 + 4 dy]``
with an **axis** (0: x, 1: y; the direction its bilinear normals turn more). Its
**level** ``L`` is the midpoint rule of ``4 * 2^L`` cells along the axis by 4 across,
each sample a sharply shaded bilinear normal weighted by the Gaussian; levels 0, 1, 2 give
the node two successive pairs, its signed changes ``dprev`` (level 1 - level 0) and
``dlast`` (2 - 1), and its estimate (level 2).

A split halves a node along its axis (a binary kd split). A child's level 0 is its
parent's level 1 restricted to the child's half (a 4 x 4 midpoint rule of the child),
and when the child keeps the parent's axis its level 1 is the parent's level 2
restricted: so a child shades only its level 2 (64 points), not three levels. Levels
record their sums per half (level 1) and per quarter (level 2) along the axis for that.

Every sample loop here is one function, :func:`_shade_cells`: the row's texel rows and
Gaussian are set up once per row (the Gaussian by its ratio recurrence along the row,
1e-15 relative), the tangent normal is lerped once and renormalised once in world space,
and the environment's two levels around the pixel ray's blur are chosen once per pixel
(:class:`_Look`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex.bump.envbound import node_cap
from fourtex.bump.envmap import CUT
from fourtex.bump.shading import WINDOW, _bilinear_normal, _lattice_form, _pixel

__all__ = ["TILE_STEPS", "BASE_LEVELS", "SELECT", "SEEN", "OUTLIER", "TileOptions", "TileOutputs", "TilePixels",
           "tiled_kernel", "new_outputs"]

#: Points per side of a node's level 0 (a root tile is 2 x 2 texels at the default spacing
#: 0.5).
TILE_STEPS = 4
#: Levels of every node (two pairs of successive estimates).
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

# Columns of a node's row in the node table ``nd``.
X0, Y0, DX, DY, DEPTH, LEAF, AXIS, WEIGHT, VMAX, GAP = range(10)
NODE_FIELDS = 10


class TileOptions(NamedTuple):
    """How the tiled kernel refines (scalars).

    Attributes
    ----------
    sigma : float
        Pixel-filter standard deviation, pixels.
    spacing : float
        First-lattice spacing ``h``, level-0 texels.
    tolerance : float
        Wanted error estimate per pixel, linear radiance.
    max_depth : int
        Most binary splits of a root (finest spacing along the axis ``h / 4 / 2^max_depth``).
    max_samples : int
        Sample cap per pixel.
    gap_test : bool
        Count possible hidden highlights (environment shading only).
    """

    sigma: float
    spacing: float
    tolerance: float
    max_depth: int
    max_samples: int
    gap_test: bool


class TileOutputs(NamedTuple):
    """Per-pixel outputs of :func:`tiled_kernel`, rows ``0..N-1``.

    Attributes
    ----------
    radiance : ndarray (N, C)
    error : ndarray (N,)
        The error estimate.
    depth : ndarray (N,) int64
        Deepest binary split.
    samples : ndarray (N,) int64
        Shading samples (0: no lattice point in the window; the caller shades it per pixel).
    capped : ndarray (N,) int64
        1 where the sample cap stopped the refinement.
    """

    radiance: np.ndarray
    error: np.ndarray
    depth: np.ndarray
    samples: np.ndarray
    capped: np.ndarray


class _Window(NamedTuple):
    """A pixel's Gaussian window in level-0 texel coordinates: centre ``(u0, w0)``, the form
    ``M = J^-T J^-1`` (``m00, m01, m11``), radius ``R`` (``|J^-1 d| <= R``) and ``inv = 1 / (2 sigma^2)``."""

    u0: float
    w0: float
    m00: float
    m01: float
    m11: float
    R: float
    inv: float


class _Look(NamedTuple):
    """How one pixel reads the shading of a sharp normal (scalars, set once per pixel).

    Envmap (``mode`` 0): the environment levels ``a`` and ``b`` around the pixel ray's own
    blur (first row ``off``, size ``w x h``, blend weight ``s``; ``sb = 0``: one level),
    as :func:`fourtex.bump.envmap.env_lookup` picks them for the variance ``ray_var``.
    Phong (``mode`` 1): the unit half vector ``(hx, hy, hz)`` (``lit`` 0 when the light
    and the camera are opposite: nothing is reflected) and the exponent.
    """

    mode: int
    off_a: int
    wa: int
    ha: int
    sa: float
    off_b: int
    wb: int
    hb: int
    sb: float
    hx: float
    hy: float
    hz: float
    lit: int
    exponent: float


class _Cells(NamedTuple):
    """A midpoint rule: ``mx x my`` cells of ``dx x dy`` from ``(x0, y0)``, its sums kept in
    ``parts`` equal pieces along ``axis``."""

    x0: float
    y0: float
    dx: float
    dy: float
    mx: int
    my: int
    axis: int
    parts: int


@njit(cache=True)
def look_of(sh, px):
    """The `_Look` of pixel ``px`` under the shader ``sh`` (:class:`fourtex.bump.shading._Shader`)."""
    if sh.mode == 0:
        kappa = 1.0 / px.ray_var if px.ray_var > 0.0 else 1e300
        nlev = sh.env_levels
        if kappa >= sh.env_kappa0:
            x = 0.0
        else:
            x = 0.5 * math.log2(sh.env_kappa0 / kappa)
        x = min(max(x, 0.0), nlev - 1.0)
        j = int(math.floor(x))
        f = x - j
        if j >= nlev - 1:
            j = nlev - 1
            f = 0.0
        jb = min(j + 1, nlev - 1)
        return _Look(0, sh.env_offsets[j], sh.env_widths[j], sh.env_heights[j], 1.0 - f,
                     sh.env_offsets[jb], sh.env_widths[jb], sh.env_heights[jb], f, 0.0, 0.0, 1.0, 0, 0.0)
    vx, vy, vz = px.to_camera
    hx = sh.light_dir[0] + vx
    hy = sh.light_dir[1] + vy
    hz = sh.light_dir[2] + vz
    hl = math.sqrt(hx * hx + hy * hy + hz * hz)
    lit = 1 if hl > 0.0 else 0
    if hl == 0.0:
        hl = 1.0
    return _Look(1, 0, 1, 1, 0.0, 0, 1, 1, 0.0, hx / hl, hy / hl, hz / hl, lit, sh.light_exponent)


@njit(cache=True, inline="always")
def _bilerp_set(env, off, w, h, phi, theta, scale, acc):
    """Set ``acc[0, :C]`` to ``scale`` times the bilinear reading of the lat-long level at
    ``(phi, theta)``; returns the reading's largest channel (before ``scale``)."""
    x = (phi / (2.0 * math.pi) + 0.5) * w - 0.5
    y = theta / math.pi * h - 0.5
    x0 = math.floor(x)
    y0 = math.floor(y)
    fx = x - x0
    fy = y - y0
    ix0 = int(x0) % w
    ix1 = (ix0 + 1) % w
    iy0 = min(max(int(y0), 0), h - 1)
    iy1 = min(max(int(y0) + 1, 0), h - 1)
    p00 = off + iy0 * w + ix0
    p10 = off + iy0 * w + ix1
    p01 = off + iy1 * w + ix0
    p11 = off + iy1 * w + ix1
    top = 0.0
    for c in range(env.shape[1]):
        val = ((1.0 - fx) * (1.0 - fy) * env[p00, c] + fx * (1.0 - fy) * env[p10, c]
               + (1.0 - fx) * fy * env[p01, c] + fx * fy * env[p11, c])
        acc[0, c] = scale * val
        top = max(top, val)
    return top


@njit(cache=True)
def _shade_cells(normals, env, color, px, look, win, cells, rec):
    """Add the midpoint rule ``cells`` inside the window ``win`` to ``rec (parts, C + 3)``:
    per piece along the axis the Gaussian-weighted radiance sums ``[:C]``, the weight sum
    ``[C]``, the points ``[C + 1]`` and the brightest sample (max channel) ``[C + 2]``.

    ``env`` (P, C) is the environment's data, ``color`` (C,) the Phong light's.
    """
    H = normals.shape[0]
    Wn = normals.shape[1]
    C = rec.shape[1] - 3
    u0, w0, m00, m01, m11, R, inv = win
    x0, y0, dx, dy, mx, my, axis, parts = cells
    T0, T1, T2 = px.tangent
    B0, B1, B2 = px.bitangent
    N0, N1, N2 = px.normal
    vx, vy, vz = px.to_camera
    one = np.empty((1, C))   # one sample's radiance
    tmp = np.empty((1, C))   # its second environment level's share
    c2 = math.exp(-2.0 * m00 * dx * dx * inv)
    for j in range(my):
        v = y0 + (j + 0.5) * dy
        dv = v - w0
        disc = (m01 * m01 - m00 * m11) * dv * dv + m00 * R * R
        if disc < 0.0:
            continue
        sq = math.sqrt(disc)
        lo = max(0, int(math.ceil((u0 + (-m01 * dv - sq) / m00 - x0) / dx - 0.5)))
        hi = min(mx - 1, int(math.floor((u0 + (-m01 * dv + sq) / m00 - x0) / dx - 0.5)))
        if hi < lo:
            continue
        yf = math.floor(v)
        fy = v - yf
        iy0 = int(yf) % H
        iy1 = (iy0 + 1) % H
        u = x0 + (lo + 0.5) * dx
        du = u - u0
        g = math.exp(-(m00 * du * du + 2.0 * m01 * du * dv + m11 * dv * dv) * inv)
        ratio = math.exp(-(m00 * (2.0 * du * dx + dx * dx) + 2.0 * m01 * dv * dx) * inv)
        col = -1.0e300
        a0 = a1 = a2 = b0 = b1 = b2 = 0.0
        row_part = (j * parts) // my
        for i in range(lo, hi + 1):
            u = x0 + (i + 0.5) * dx
            xf = math.floor(u)
            fx = u - xf
            if xf != col:
                # The two texel columns of this cell, lerped to the row once.
                col = xf
                ix0 = int(xf) % Wn
                ix1 = (ix0 + 1) % Wn
                a0 = normals[iy0, ix0, 0] + fy * (normals[iy1, ix0, 0] - normals[iy0, ix0, 0])
                a1 = normals[iy0, ix0, 1] + fy * (normals[iy1, ix0, 1] - normals[iy0, ix0, 1])
                a2 = normals[iy0, ix0, 2] + fy * (normals[iy1, ix0, 2] - normals[iy0, ix0, 2])
                b0 = normals[iy0, ix1, 0] + fy * (normals[iy1, ix1, 0] - normals[iy0, ix1, 0])
                b1 = normals[iy0, ix1, 1] + fy * (normals[iy1, ix1, 1] - normals[iy0, ix1, 1])
                b2 = normals[iy0, ix1, 2] + fy * (normals[iy1, ix1, 2] - normals[iy0, ix1, 2])
            tx = a0 + fx * (b0 - a0)
            ty = a1 + fx * (b1 - a1)
            tz = a2 + fx * (b2 - a2)
            # Renormalised once, in world space (the frame is linear: the same direction).
            nx = tx * T0 + ty * B0 + tz * N0
            ny = tx * T1 + ty * B1 + tz * N1
            nz = tx * T2 + ty * B2 + tz * N2
            ln = math.sqrt(nx * nx + ny * ny + nz * nz)
            if ln == 0.0:   # no direction: the geometric normal, as a lobe of no direction
                nx, ny, nz = N0, N1, N2
                ln = math.sqrt(nx * nx + ny * ny + nz * nz)
            nx /= ln
            ny /= ln
            nz /= ln
            part = row_part if axis == 1 else (i * parts) // mx
            if look.mode == 0:
                nv = nx * vx + ny * vy + nz * vz
                rx = 2.0 * nv * nx - vx
                ry = 2.0 * nv * ny - vy
                rz = 2.0 * nv * nz - vz
                rl = math.sqrt(rx * rx + ry * ry + rz * rz)
                phi = math.atan2(rx, -rz)
                theta = math.acos(min(max(ry / rl, -1.0), 1.0)) if rl > 0.0 else 0.0
                top = _bilerp_set(env, look.off_a, look.wa, look.ha, phi, theta, look.sa, one)
                if look.sb > 0.0:
                    _bilerp_set(env, look.off_b, look.wb, look.hb, phi, theta, look.sb, tmp)
                    top = 0.0
                    for c in range(C):
                        one[0, c] += tmp[0, c]
                        top = max(top, one[0, c])
            else:
                val = 0.0
                if look.lit:
                    cs = nx * look.hx + ny * look.hy + nz * look.hz
                    val = max(cs, 0.0) ** look.exponent
                top = 0.0
                for c in range(C):
                    one[0, c] = val * color[c]
                    top = max(top, one[0, c])
            for c in range(C):
                rec[part, c] += g * one[0, c]
            rec[part, C] += g
            rec[part, C + 1] += 1.0
            rec[part, C + 2] = max(rec[part, C + 2], top)
            g *= ratio
            ratio *= c2


@njit(cache=True)
def _level_cells(nd, k, level, parts):
    """The midpoint rule of node ``k``'s level ``level`` (``4 * 2^level`` cells along its axis)."""
    f = 1 << level
    if nd[k, AXIS] == 0.0:
        return _Cells(nd[k, X0], nd[k, Y0], nd[k, DX] / f, nd[k, DY], TILE_STEPS * f, TILE_STEPS, 0, parts)
    return _Cells(nd[k, X0], nd[k, Y0], nd[k, DX], nd[k, DY] / f, TILE_STEPS, TILE_STEPS * f, 1, parts)


class TilePixels(NamedTuple):
    """The pixels the tiled kernel shades.

    Attributes
    ----------
    s, t : ndarray (N,) float64
        Normalised normal-map coordinates (wrapped).
    J : ndarray (N, 2, 2) float64
        Footprints, level-0 normal-map texels per pixel.
    """

    s: np.ndarray
    t: np.ndarray
    J: np.ndarray


class _Ctx(NamedTuple):
    """What the per-node steps of one pixel read: the normals (H, W, 3), the environment's
    data (P, C) and the Phong light's colour (C,), the max mip, the pixel (`_Pixel`), how
    it shades (`_Look`), its window (`_Window`) and the lookup's blur ``pad`` (radians)."""

    normals: np.ndarray
    env: np.ndarray
    color: np.ndarray
    mip: tuple
    px: tuple
    look: tuple
    win: tuple
    pad: float


class _Nodes(NamedTuple):
    """One pixel's node table, row ``k`` per node.

    Attributes
    ----------
    nd : ndarray (rows, NODE_FIELDS)
        Geometry and state: X0, Y0, DX, DY, DEPTH (binary splits from the root), LEAF
        (0/1), AXIS (0/1), WEIGHT (level 2's weight sum), VMAX (brightest sample, max
        channel), GAP (possible hidden highlight).
    S : ndarray (rows, C)
        Level 2's weighted radiance sums.
    DP, DL : ndarray (rows, C)
        The changes of the mean from level 0 to 1 and from 1 to 2.
    H1 : ndarray (rows, 2, C + 3)
        Level 1's sums per half along the axis (as `_shade_cells` records them).
    Q2 : ndarray (rows, 4, C + 3)
        Level 2's sums per quarter along the axis.
    """

    nd: np.ndarray
    S: np.ndarray
    DP: np.ndarray
    DL: np.ndarray
    H1: np.ndarray
    Q2: np.ndarray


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
def _new_nodes(rows, C):
    """An empty node table for ``rows`` nodes of ``C`` channels."""
    return _Nodes(np.zeros((rows, NODE_FIELDS)), np.zeros((rows, C)), np.zeros((rows, C)), np.zeros((rows, C)),
                  np.zeros((rows, 2, C + 3)), np.zeros((rows, 4, C + 3)))


@njit(cache=True)
def _room(nodes, rows):
    """``nodes`` with room for ``rows`` nodes."""
    return _Nodes(_grow(nodes.nd, rows), _grow(nodes.S, rows), _grow(nodes.DP, rows), _grow(nodes.DL, rows),
                  _grow(nodes.H1, rows), _grow(nodes.Q2, rows))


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


@njit(cache=True)
def _shade_level(ctx, nd, k, level, rec):
    """Shade node ``k``'s level ``level`` into ``rec (parts, C + 3)`` (zeroed first; its
    pieces along the axis: ``rec.shape[0]``); returns the points shaded."""
    rec[:, :] = 0.0
    _shade_cells(ctx.normals, ctx.env, ctx.color, ctx.px, ctx.look, ctx.win,
                 _level_cells(nd, k, level, rec.shape[0]), rec)
    n = 0.0
    for p in range(rec.shape[0]):
        n += rec[p, rec.shape[1] - 2]
    return int(n)


@njit(cache=True, inline="always")
def _change(old, new, c, C):
    """The change of the mean from record ``old`` to ``new`` (C + 3 each) in channel ``c``:
    0 if ``new`` has no point, its whole mean if ``old`` has none."""
    if new[C] <= 0.0:
        return 0.0
    m_old = old[c] / old[C] if old[C] > 0.0 else 0.0
    return new[c] / new[C] - m_old


@njit(cache=True)
def _finish(ctx, nodes, k, r0, r1, r2, gap_test):
    """Node ``k`` from its three levels' records ``r0, r1, r2`` (C + 3 each): its estimate,
    changes, brightest sample and possible hidden highlight."""
    nd = nodes.nd
    C = nodes.S.shape[1]
    for c in range(C):
        nodes.S[k, c] = r2[c]
        nodes.DP[k, c] = _change(r0, r1, c, C)
        nodes.DL[k, c] = _change(r1, r2, c, C)
    nd[k, WEIGHT] = r2[C]
    nd[k, VMAX] = max(r0[C + 2], r1[C + 2], r2[C + 2])
    nd[k, LEAF] = 1.0
    nd[k, GAP] = 0.0
    if gap_test and ctx.look.mode == 0 and r2[C] > 0.0:
        cap = node_cap(ctx.normals, ctx.px, ctx.mip, ctx.pad, nd[k, X0], nd[k, Y0], TILE_STEPS * nd[k, DX],
                       TILE_STEPS * nd[k, DY])
        nd[k, GAP] = max(0.0, SEEN * cap - nd[k, VMAX])


@njit(cache=True, inline="always")
def _total(rec, out):
    """``out`` (C + 3) = the sum of ``rec``'s pieces (points and sums added, maxima maxed)."""
    M = rec.shape[1]
    out[:] = 0.0
    for p in range(rec.shape[0]):
        for c in range(M - 1):
            out[c] += rec[p, c]
        out[M - 1] = max(out[M - 1], rec[p, M - 1])


@njit(cache=True)
def _root(ctx, nodes, k, x0, y0, h, gap_test, scratch):
    """Root node ``k`` at ``(x0, y0)`` (sides ``TILE_STEPS h``): its axis and three levels.
    ``scratch`` (4, C + 3). Returns the points shaded."""
    nd = nodes.nd
    nd[k, X0] = x0
    nd[k, Y0] = y0
    nd[k, DX] = h
    nd[k, DY] = h
    nd[k, DEPTH] = 0.0
    nd[k, AXIS] = _node_axis(ctx.normals, x0, y0, TILE_STEPS * h, TILE_STEPS * h)
    n = _shade_level(ctx, nd, k, 0, scratch[:1])
    r0 = scratch[1]
    _total(scratch[:1], r0)
    n += _shade_level(ctx, nd, k, 1, nodes.H1[k])
    n += _shade_level(ctx, nd, k, 2, nodes.Q2[k])
    r1 = scratch[2]
    r2 = scratch[3]
    _total(nodes.H1[k], r1)
    _total(nodes.Q2[k], r2)
    _finish(ctx, nodes, k, r0, r1, r2, gap_test)
    return n


@njit(cache=True)
def _child(ctx, nodes, p, half, k, gap_test, scratch):
    """Node ``k``: half ``half`` of node ``p`` along ``p``'s axis. Its level 0 is ``p``'s level 1
    on that half; keeping ``p``'s axis, its level 1 is ``p``'s level 2 there (its halves
    ``p``'s quarters); it shades the rest. Returns the points shaded."""
    nd = nodes.nd
    along_x = nd[p, AXIS] == 0.0
    nd[k, DX] = 0.5 * nd[p, DX] if along_x else nd[p, DX]
    nd[k, DY] = nd[p, DY] if along_x else 0.5 * nd[p, DY]
    nd[k, X0] = nd[p, X0] + (half * TILE_STEPS * nd[k, DX] if along_x else 0.0)
    nd[k, Y0] = nd[p, Y0] + (0.0 if along_x else half * TILE_STEPS * nd[k, DY])
    nd[k, DEPTH] = nd[p, DEPTH] + 1.0
    nd[k, AXIS] = _node_axis(ctx.normals, nd[k, X0], nd[k, Y0], TILE_STEPS * nd[k, DX], TILE_STEPS * nd[k, DY])
    r0 = scratch[1]
    r0[:] = nodes.H1[p, half]
    n = 0
    if nd[k, AXIS] == nd[p, AXIS]:
        nodes.H1[k, 0] = nodes.Q2[p, 2 * half]
        nodes.H1[k, 1] = nodes.Q2[p, 2 * half + 1]
    else:
        n += _shade_level(ctx, nd, k, 1, nodes.H1[k])
    n += _shade_level(ctx, nd, k, 2, nodes.Q2[k])
    r1 = scratch[2]
    r2 = scratch[3]
    _total(nodes.H1[k], r1)
    _total(nodes.Q2[k], r2)
    _finish(ctx, nodes, k, r0, r1, r2, gap_test)
    return n


@njit(cache=True, inline="always")
def _cell_weight(nd, k, h):
    """Node ``k``'s weight factor per first-lattice cell ``h^2``: its level 2 has 4 points per ``dx dy``."""
    return 0.25 * nd[k, DX] * nd[k, DY] / (h * h)


@njit(cache=True, inline="always")
def _node_error(nodes, k):
    """Largest |change| of node ``k`` over channels and its last two pairs."""
    e = 0.0
    for c in range(nodes.DP.shape[1]):
        e = max(e, abs(nodes.DP[k, c]), abs(nodes.DL[k, c]))
    return e


@njit(cache=True)
def _excess(nodes, k, h, opt, wavg):
    """How far leaf ``k``'s weighted change -- or its possible hidden highlight (the
    brightest environment it could read above its brightest sample) over 4 TILE_STEPS, one of
    its columns along the axis -- exceeds its share of the tolerance (0: within it, not a
    leaf, or at the depth limit). Shares: half the leaf's weight plus half the mean root
    weight of its area; they sum to ``tolerance`` times the pixel's weight."""
    nd = nodes.nd
    if nd[k, LEAF] == 0.0 or nd[k, WEIGHT] <= 0.0 or nd[k, DEPTH] >= opt.max_depth:
        return 0.0
    area = nd[k, DX] * nd[k, DY] / (h * h)
    wb = nd[k, WEIGHT] * _cell_weight(nd, k, h)
    e = max(_node_error(nodes, k), nd[k, GAP] / (4.0 * TILE_STEPS))
    return max(0.0, wb * e - opt.tolerance * 0.5 * (wb + wavg * area))


@njit(cache=True)
def _pixel_error(nodes, used, h, tolerance, wavg, acc):
    """The pixel's error estimate, max over channels: the larger of the signed sums of its
    last two changes over the leaves within OUTLIER times their share of the tolerance
    (their quadrature noise cancels), plus the weighted |change| of the leaves above it
    (theirs may not: two half-resolved highlights must not cancel), plus the leaves'
    possible hidden highlights (``GAP`` / 4 TILE_STEPS); weights as in the estimate;
    ``acc`` (2, C) scratch."""
    nd = nodes.nd
    C = nodes.DP.shape[1]
    acc[:, :] = 0.0
    wtot = 0.0
    loose = 0.0
    for k in range(used):
        if nd[k, LEAF] > 0.0 and nd[k, WEIGHT] > 0.0:
            area = nd[k, DX] * nd[k, DY] / (h * h)
            f = _cell_weight(nd, k, h) * nd[k, WEIGHT]
            wtot += f
            loose += f * nd[k, GAP] / (4.0 * TILE_STEPS)
            e = _node_error(nodes, k)
            if f * e > OUTLIER * tolerance * 0.5 * (f + wavg * area):
                loose += f * e
            else:
                for c in range(C):
                    acc[0, c] += f * nodes.DP[k, c]
                    acc[1, c] += f * nodes.DL[k, c]
    e = 0.0
    for c in range(C):
        e = max(e, abs(acc[0, c]), abs(acc[1, c]))
    return (e + loose) / wtot


@njit(cache=True)
def _split_round(ctx, nodes, used, h, opt, wavg, total, scratch):
    """One refinement round: split the leaves within SELECT of the worst excess, worst
    first, each into its two halves. Returns ``(nodes, used, total, deepest, state)``:
    ``state`` 0 = split some, 1 = nothing to split, 2 = the sample cap stopped it."""
    worst = 0.0
    for k in range(used):
        worst = max(worst, _excess(nodes, k, h, opt, wavg))
    if worst == 0.0:
        return nodes, used, total, 0, 1
    sel = np.empty(used, np.int64)
    exc = np.empty(used)
    ns = 0
    for k in range(used):
        e = _excess(nodes, k, h, opt, wavg)
        if e >= SELECT * worst:
            sel[ns] = k
            exc[ns] = -e
            ns += 1
    order = np.argsort(exc[:ns], kind="mergesort")
    deepest = 0
    C = nodes.S.shape[1]
    for o in range(ns):
        k = sel[order[o]]
        # Two children each shade a level 2 of the parent's level-2 density, twice over.
        n2 = 0.0
        for q in range(4):
            n2 += nodes.Q2[k, q, C + 1]
        if total + 2.0 * n2 > opt.max_samples:
            return nodes, used, total, deepest, 2
        nodes = _room(nodes, used + 2)
        nodes.nd[k, LEAF] = 0.0
        for half in range(2):
            total += _child(ctx, nodes, k, half, used + half, opt.gap_test, scratch)
        deepest = max(deepest, int(nodes.nd[k, DEPTH]) + 1)
        used += 2
    return nodes, used, total, deepest, 0


@njit(cache=True)
def _estimate(nodes, used, h, out, n):
    """``out[n]``: the pixel's radiance, the leaves' level-2 sums over their weights."""
    nd = nodes.nd
    C = nodes.S.shape[1]
    wtot = 0.0
    for c in range(C):
        out[n, c] = 0.0
    for k in range(used):
        if nd[k, LEAF] > 0.0 and nd[k, WEIGHT] > 0.0:
            f = _cell_weight(nd, k, h)
            wtot += nd[k, WEIGHT] * f
            for c in range(C):
                out[n, c] += nodes.S[k, c] * f
    for c in range(C):
        out[n, c] /= wtot


@njit(cache=True)
def _pixel_ctx(normals, sh, mip, px, J, s, t, n, sigma):
    """Pixel ``n``'s `_Ctx` (frame ``px``, footprint ``J[n]`` at ``(s[n], t[n])``)."""
    H = normals.shape[0]
    Wn = normals.shape[1]
    R = WINDOW * sigma
    # The lookup's blur beyond level 0 spreads the map's maxima by its kernel's cut.
    pad = 0.0
    if sh.mode == 0 and px.ray_var > 0.0 and 1.0 / px.ray_var < sh.env_kappa0:
        x = 0.5 * math.log2(sh.env_kappa0 * px.ray_var)
        pad = math.sqrt(2.0 * CUT * 4.0 ** (math.floor(x) + 1.0) / sh.env_kappa0)
    u0 = (s[n] - math.floor(s[n])) * Wn - 0.5
    w0 = (t[n] - math.floor(t[n])) * H - 0.5
    m00, m01, m11, _hv, _area = _lattice_form(J, n, R, 1.0)
    win = _Window(u0, w0, m00, m01, m11, R, 1.0 / (2.0 * sigma * sigma))
    return _Ctx(normals, sh.env_data, sh.light_color, mip, px, look_of(sh, px), win, pad)


@njit(cache=True, nogil=True)
def tiled_kernel(normals, pix, fr, sh, mip, opt, out, lo, hi):
    """The tiled converged reference (module docstring) of pixels ``lo..hi-1`` of ``pix``
    (`TilePixels`) with frames ``fr`` (`_Frames`) under the shader ``sh`` and the max mip
    ``mip`` (:class:`fourtex.bump.envbound.MaxMip`), options ``opt`` (`TileOptions`), into
    the rows of ``out`` (`TileOutputs`).

    Roots are the TILE_STEPS x TILE_STEPS-point tiles of the first lattice that meet the
    window; while the pixel's error estimate exceeds the tolerance, rounds split the
    leaves whose excess is within SELECT of the worst (``_split_round``), up to the depth
    and the sample cap. Pixels run one after the other: the result of each depends on
    its own inputs only, so any split into row ranges gives the same bits.
    """
    h = opt.spacing
    T = TILE_STEPS * h
    C = out.radiance.shape[1]
    acc = np.empty((2, C))
    scratch = np.empty((4, C + 3))
    for n in range(lo, hi):
        px = _pixel(fr, n)
        ctx = _pixel_ctx(normals, sh, mip, px, pix.J, pix.s, pix.t, n, opt.sigma)
        win = ctx.win
        hu = win.R * math.sqrt(pix.J[n, 0, 0] ** 2 + pix.J[n, 0, 1] ** 2)
        hv = win.R * math.sqrt(pix.J[n, 1, 0] ** 2 + pix.J[n, 1, 1] ** 2)
        ax = int(math.floor((win.u0 - hu) / T))
        by = int(math.floor((win.w0 - hv) / T))
        nx = int(math.floor((win.u0 + hu) / T)) - ax + 1
        nt = nx * (int(math.floor((win.w0 + hv) / T)) - by + 1)
        nodes = _new_nodes(nt + 64, C)
        total = 0
        wtot = 0.0
        full = 0
        for k in range(nt):
            total += _root(ctx, nodes, k, (ax + k % nx) * T, (by + k // nx) * T, h, opt.gap_test, scratch)
            if nodes.nd[k, WEIGHT] > 0.0:
                wtot += nodes.nd[k, WEIGHT] * _cell_weight(nodes.nd, k, h)
                full += 1
        out.samples[n] = total
        if full == 0:
            out.samples[n] = 0
            continue
        wavg = wtot / full
        used = nt
        deepest = 0
        cap = 0
        while _pixel_error(nodes, used, h, opt.tolerance, wavg, acc) > opt.tolerance:
            nodes, used, total, d, state = _split_round(ctx, nodes, used, h, opt, wavg, total, scratch)
            deepest = max(deepest, d)
            if state == 2:
                cap = 1
            if state != 0:
                break
        _estimate(nodes, used, h, out.radiance, n)
        out.error[n] = _pixel_error(nodes, used, h, opt.tolerance, wavg, acc)
        out.depth[n] = deepest
        out.samples[n] = total
        out.capped[n] = cap


def new_outputs(n: int, channels: int) -> TileOutputs:
    """Zeroed `TileOutputs` for ``n`` pixels."""
    return TileOutputs(np.zeros((n, channels)), np.zeros(n), np.zeros(n, np.int64), np.zeros(n, np.int64),
                       np.zeros(n, np.int64))
